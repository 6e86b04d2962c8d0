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
