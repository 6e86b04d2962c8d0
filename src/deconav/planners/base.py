"""The one interface every planner and policy implements."""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Controller(Protocol):
    """Drives one robot through an episode.

    ``reset(info)`` receives the ``info`` of ``env.reset``; ``act(obs, info)`` receives the latest
    observation and info and returns an action of the env's action space. Map-based planners may
    read the map from ``env`` given at construction; learned policies see only ``obs``.
    """

    name: str

    def reset(self, info: dict[str, Any]) -> None: ...

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> Any: ...


@runtime_checkable
class PathPlanner(Protocol):
    """Plans a path on the static map, for :class:`~deconav.planners.follower.PlannerController`.

    ``plan(start_xy, goal_xy, detour_tolerance=None)`` returns waypoints ``(k, 2)`` or None. A
    planner that keeps several safety margins takes a narrower one when it saves a detour of
    more than the factor ``detour_tolerance`` (None: the planner's own; ``math.inf``: the widest
    margin that has a path at all, what the stuck robot's recovery asks for).
    """

    name: str

    def plan(
        self,
        start: tuple[float, float],
        goal: tuple[float, float],
        detour_tolerance: float | None = None,
    ) -> np.ndarray | None: ...
