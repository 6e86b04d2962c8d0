"""Replanning for dynamic scenes: a costmap of the static map plus the current lidar hits.

As Nav2 runs a global planner on a costmap whose obstacle layer marks the latest scan: every
``replan_period`` steps, and at once when an obstacle comes onto the path ahead, the planner plans
again with the lidar hits that are not explained by the static map marked as obstacles (inflated
by the collision radius and a margin). Between replans the same safe tracker as in static scenes
follows the path, checking its arcs against the map *and* the hits, so it slows, turns or stops
when something is in the way at close range.

    scan --> hits off the static map --> costmap --> A* --> path --> safe pure pursuit --> (v, w)

The static map is the simulator's own (``astar-replan``: on a site scenario the clutter is part
of it, which no robot is told) or the scenario's known plan (``astar-replan-known-plan``: walls,
columns and doors; pallets, scaffolds and dropped material are hits like the workers, seen only
when the lidar reaches them, and a path planned through one is replanned when it comes into
view; a return's reach there grows with its range, see
:class:`~deconav.planners.follower.PlannerController`). On a scenario without clutter the two
plan on the same map and see the same returns.

The planner does not know the obstacles' velocities, so a worker walking into a stopped robot
still hits it: such collisions are reported as they happen.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from deconav.envs.core import NavCore
from deconav.planners.follower import PlannerController, to_action
from deconav.planners.lidar import ScanObstacles


class ReplanningController(PlannerController):
    """A planner + safe pure pursuit that replans on a costmap with the current lidar hits.

    Args:
        core: the env's NavCore (map, robot, lidar).
        planner: has ``plan(start, goal, obstacles=..., obstacle_radius=...)`` (``AStarPlanner``),
            on ``core.scenario.known_plan`` when ``known_plan``.
        replan_period: steps between replans (5 steps = 1 s at the scenarios' 0.2 s period).
        lookahead: pure-pursuit look-ahead (m).
        obstacle_radius: how far beyond a hit point an obstacle is assumed to reach (m): a moving
            disc is seen by few beams, so its surface between them is nearer than the hits.
        static_tolerance: hits within this distance (m) of the static map are the map itself.
        blocked_ahead: an obstacle within this distance (m) along the path triggers a replan.
        known_plan: the static map is the scenario's known plan (True) or the simulator's map.
    """

    def __init__(
        self,
        core: NavCore,
        planner,
        replan_period: int = 5,
        lookahead: float = 0.3,
        obstacle_radius: float = 0.2,
        static_tolerance: float = 0.06,
        blocked_ahead: float = 1.5,
        known_plan: bool = False,
    ):
        super().__init__(core, planner, lookahead, known_plan=known_plan,
                         obstacle_radius=obstacle_radius)  # fmt: skip
        self.name = f"{planner.name}-replan" + ("-known-plan" if known_plan else "")
        self.replan_period = replan_period
        self.blocked_ahead = blocked_ahead
        self.scan = ScanObstacles(core, self.tracker.static_map, static_tolerance)
        self.dt = self.scan.dt
        self._since_plan = 0

    def reset(self, info: dict[str, Any]) -> None:
        super().reset(info)
        self._since_plan = 0

    def hits(self, pose: np.ndarray) -> np.ndarray:
        """World points ``(k, 2)`` of the current scan's returns that the static map does not
        explain (:meth:`ScanObstacles.hits`)."""
        return self.scan.hits(pose)

    def velocities(self, hits: np.ndarray) -> np.ndarray:
        """Per-hit velocity estimates (m/s), :meth:`ScanObstacles.velocities`."""
        return self.scan.velocities(hits)

    def _path_blocked(self, pose: np.ndarray, obstacles: np.ndarray) -> bool:
        """Whether an obstacle lies on the next ``blocked_ahead`` metres of the path."""
        if self.path is None or not len(obstacles):
            return False
        p = self.path[self.follower._progress :]
        seg = np.diff(p, axis=0)
        n = np.maximum(np.ceil(np.hypot(*seg.T) / 0.05).astype(int), 1)
        pts = np.concatenate([p[k] + np.linspace(0, 1, n[k], endpoint=False)[:, None] * seg[k]
                              for k in range(len(seg))] + [p[-1:]])  # fmt: skip
        along = np.r_[0.0, np.cumsum(np.hypot(*np.diff(pts, axis=0).T))]
        pts = pts[along <= self.blocked_ahead]
        gap = (np.hypot(*(pts[:, None, :] - obstacles[None]).transpose(2, 0, 1)) - self.reach).min()
        return bool(gap < self.tracker.collision_radius)

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> Any:
        pose = info["pose"]
        obstacles = self.scan.hits(pose)
        self._see(obstacles, pose)  # the tracker checks its arcs against where the hits will be
        self._since_plan += 1
        if self._since_plan >= self.replan_period or self._path_blocked(pose, obstacles):
            self._since_plan = 0
            path = self.planner.plan(
                (pose[0], pose[1]), (self._goal[0], self._goal[1]),
                obstacles=obstacles, obstacle_radius=self.reach,
            )  # fmt: skip
            if path is not None:
                self._set_path(path)
        if self.path is None:
            return to_action(self.core, 0.0, 0.0)
        return self._steer(pose)
