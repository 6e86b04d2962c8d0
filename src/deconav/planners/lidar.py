"""What a map-based controller believes is static, and what its lidar sees beyond that.

A controller plans on a map it is given: the simulator's own (the true map: on a site scenario
that includes the clutter, which no robot is told) or :attr:`Scenario.known_plan` (walls,
columns and doors only, what a building model or the site drawing gives). Whatever the map does
not explain the robot must see: :class:`ScanObstacles` turns the current scan into the world
points that lie off the believed map, grouped into blobs with velocities, which the tracker
keeps its arcs clear of and the replanner marks in its costmap.

    scan --(off the believed map)--> hits --(blobs, matched to the last scan)--> velocities
"""

from __future__ import annotations

import math

import numpy as np

from deconav.envs.core import NavCore
from deconav.sim import kernels
from deconav.sim.grid import OccupancyGrid


class StaticMap:
    """Clearance lookups on a map the controller believes, read as the simulator reads its own
    (bilinear on the framed grid's clearance field: on the simulator's map, bitwise the same as
    ``BatchSim.static_clearance``).

    Args:
        grid: the believed map (e.g. ``Scenario.known_plan``).
    """

    def __init__(self, grid: OccupancyGrid):
        framed = grid.framed()
        self.grid = grid
        self._field = framed.clearance
        self._origin = framed.origin
        self._inv_res = 1.0 / float(grid.resolution)

    def static_clearance(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Distance (m) from world points ``(x, y)`` (arrays of one shape) to the map's nearest
        obstacle."""
        xs = np.ascontiguousarray(x, dtype=np.float64)
        ys = np.ascontiguousarray(y, dtype=np.float64)
        ox, oy = self._origin
        d = kernels.clearance_many(self._field, ox, oy, self._inv_res, xs.ravel(), ys.ravel())
        return d.reshape(xs.shape)


def believed_map(core: NavCore, known_plan: bool):
    """What a controller on ``core`` takes as static: the simulator itself (the true map) or a
    :class:`StaticMap` of the scenario's known plan."""
    return StaticMap(core.scenario.known_plan) if known_plan else core.sim


class ScanObstacles:
    """The current scan's returns that the believed map does not explain, and their velocities.

    Args:
        core: the env's NavCore (its lidar and latest ranges).
        static_map: has ``static_clearance(x, y)``: the simulator (true map) or a
            :class:`StaticMap`.
        static_tolerance: returns within this distance (m) of the map are the map itself.
        blob_gap: returns nearer than this (m) to each other belong to one obstacle.
        max_speed: fastest an obstacle is taken to move (m/s), for matching blobs between scans.
    """

    def __init__(
        self,
        core: NavCore,
        static_map,
        static_tolerance: float = 0.06,
        blob_gap: float = 0.2,
        max_speed: float = 0.6,
    ):
        self.core = core
        self.static_map = static_map
        self.static_tolerance = static_tolerance
        self.blob_gap = blob_gap
        self.max_speed = max_speed
        lidar = core.world.lidar
        self._cos, self._sin = np.cos(lidar.offsets), np.sin(lidar.offsets)
        self._range_max = lidar.range_max
        self.dt = core.world.episode.dt
        self._prev_centroids = np.zeros((0, 2))

    def reset(self) -> None:
        self._prev_centroids = np.zeros((0, 2))

    def hits(self, pose: np.ndarray) -> np.ndarray:
        """World points ``(k, 2)`` of the current scan's returns off the believed map."""
        ranges = self.core.sim.ranges[0].astype(np.float64)
        x, y, th = pose
        c, s = math.cos(th), math.sin(th)
        ret = ranges < self._range_max * 0.999
        d = ranges[ret]
        bc, bs = self._cos[ret], self._sin[ret]
        pts = np.c_[x + d * (c * bc - s * bs), y + d * (s * bc + c * bs)]
        static = self.static_map.static_clearance(pts[:, 0], pts[:, 1])
        return pts[static > self.static_tolerance]

    def velocities(self, hits: np.ndarray) -> np.ndarray:
        """Per-hit velocity estimates (m/s): hits are grouped into blobs (one per obstacle),
        each blob's centroid is matched to the nearest centroid of the previous scan (a blob
        seen for the first time, or farther than ``max_speed`` allows, stands still)."""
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
