"""Replanning for dynamic scenes: a costmap of the static map plus the current lidar hits.

As Nav2 runs a global planner on a costmap whose obstacle layer marks the latest scan: every
``replan_period`` steps, and at once when an obstacle comes onto the path ahead, the planner plans
again with the lidar hits that are not explained by the static map marked as obstacles (inflated
by the collision radius and a margin). Between replans the same safe tracker as in static scenes
follows the path, checking its arcs against the map *and* the hits, so it slows, turns or stops
when something is in the way at close range.

    scan --> hits off the static map --> costmap --> A* --> path --> safe pure pursuit --> (v, w)

The planner sees the map (it is a map-based method) and the current scan; it does not know the
obstacles' velocities, so a worker walking into a stopped robot still hits it: such collisions are
reported as they happen.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from deconav.envs.core import NavCore
from deconav.planners.follower import PlannerController, to_action


class ReplanningController(PlannerController):
    """A planner + safe pure pursuit that replans on a costmap with the current lidar hits.

    Args:
        core: the env's NavCore (map, robot, lidar).
        planner: has ``plan(start, goal, obstacles=..., obstacle_radius=...)`` (``AStarPlanner``).
        replan_period: steps between replans (5 steps = 1 s at the scenarios' 0.2 s period).
        lookahead: pure-pursuit look-ahead (m).
        obstacle_radius: how far beyond a hit point an obstacle is assumed to reach (m): a moving
            disc is seen by few beams, so its surface between them is nearer than the hits.
        static_tolerance: hits within this distance (m) of the static map are the map itself.
        blocked_ahead: an obstacle within this distance (m) along the path triggers a replan.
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
    ):
        super().__init__(core, planner, lookahead)
        self.name = f"{planner.name}-replan"
        self.replan_period = replan_period
        self.obstacle_radius = obstacle_radius
        self.static_tolerance = static_tolerance
        self.blocked_ahead = blocked_ahead
        # The tracker keeps its arcs clear of the hits, less half the reach they stand for.
        self.tracker.obstacle_margin = obstacle_radius * 0.5
        lidar = core.world.lidar
        self._cos, self._sin = np.cos(lidar.offsets), np.sin(lidar.offsets)
        self._range_max = lidar.range_max
        self.dt = core.world.episode.dt
        self.blob_gap = 0.2
        self.max_speed = 0.6
        self._prev_centroids = np.zeros((0, 2))
        self._since_plan = 0

    def reset(self, info: dict[str, Any]) -> None:
        super().reset(info)
        self.tracker.obstacles = np.zeros((0, 2))
        self.tracker.obstacle_velocity = np.zeros((0, 2))
        self._prev_centroids = np.zeros((0, 2))
        self._since_plan = 0

    def hits(self, pose: np.ndarray) -> np.ndarray:
        """World points ``(k, 2)`` of the current scan's returns that the static map does not explain."""
        ranges = self.core.sim.ranges[0].astype(np.float64)
        x, y, th = pose
        c, s = math.cos(th), math.sin(th)
        ret = ranges < self._range_max * 0.999
        d = ranges[ret]
        bc, bs = self._cos[ret], self._sin[ret]
        pts = np.c_[x + d * (c * bc - s * bs), y + d * (s * bc + c * bs)]
        static = self.core.sim.static_clearance(pts[:, 0], pts[:, 1])
        return pts[static > self.static_tolerance]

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
        gap = np.hypot(*(pts[:, None, :] - obstacles[None]).transpose(2, 0, 1)).min()
        return bool(gap < self.tracker.collision_radius + self.obstacle_radius)

    def velocities(self, hits: np.ndarray) -> np.ndarray:
        """Per-hit velocity estimates (m/s): hits are grouped into blobs (one per obstacle),
        each blob's centroid is matched to the nearest centroid of the previous scan."""
        vel = np.zeros_like(hits)
        if not len(hits):
            self._prev_centroids = np.zeros((0, 2))
            return vel
        # Single-linkage blobs: hits within blob_gap of each other belong to one obstacle.
        label = np.arange(len(hits))
        near = np.hypot(*(hits[:, None] - hits[None]).transpose(2, 0, 1)) < self.blob_gap
        for _ in range(len(hits)):
            new = np.where(near, label[None, :], len(hits)).min(axis=1)
            if (new == label).all():
                break
            label = new
        blobs = np.unique(label)
        centroids = np.array([hits[label == b].mean(axis=0) for b in blobs])
        prev = self._prev_centroids
        if len(prev):
            dist = np.hypot(*(centroids[:, None] - prev[None]).transpose(2, 0, 1))
            j = dist.argmin(axis=1)
            ok = dist[np.arange(len(blobs)), j] < self.max_speed * self.dt
            for b, bv in zip(blobs, (centroids - prev[j]) / self.dt, strict=True):
                if ok[blobs == b][0]:
                    vel[label == b] = bv
        self._prev_centroids = centroids
        return vel

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> Any:
        pose = info["pose"]
        obstacles = self.hits(pose)
        # The tracker checks its arcs against where the hits will be.
        self.tracker.obstacles = obstacles
        self.tracker.obstacle_velocity = self.velocities(obstacles)
        self._since_plan += 1
        if self._since_plan >= self.replan_period or self._path_blocked(pose, obstacles):
            self._since_plan = 0
            path = self.planner.plan(
                (pose[0], pose[1]), (self._goal[0], self._goal[1]),
                obstacles=obstacles, obstacle_radius=self.obstacle_radius,
            )  # fmt: skip
            if path is not None:
                self._set_path(path)
        if self.path is None:
            return to_action(self.core, 0.0, 0.0)
        return super().act(obs, info)
