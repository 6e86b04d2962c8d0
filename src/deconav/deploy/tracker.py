"""A lidar tracker of moving obstacles on a known map: what the models that read obstacle tracks
(``obstacle_tracks``, ``action_lookahead``) need on a robot, from the scan alone.

    returns --> not explained by the map --> clusters --> disc centres --> associated to tracks
            --> constant-velocity Kalman filter per track --> (x, y, vx, vy, radius)

* A return is the map's if the static map's clearance at it is below ``static_tolerance`` plus
  four standard deviations of the scanner's range noise (``range_noise`` times the range).
* Returns closer than ``cluster_gap`` to each other form one cluster (single linkage).
* A cluster's centre: each return pushed ``radius`` further along its ray (a return lies on the
  near side of a disc), averaged.
* Clusters are assigned to the tracks' predictions by the Hungarian method on distance, within
  ``gate``; an unassigned cluster starts a track (velocity 0, uncertain); a track unseen for more
  than ``max_misses`` updates (occluded, or gone) or predicted beyond the lidar's range is dropped.
* Each track is a constant-velocity Kalman filter (state x, y, vx, vy; white-acceleration process
  noise ``accel_std``, position measurements of ``meas_std``).

Positions are in the frame of the pose given to :meth:`LidarTracker.update` (the map's).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from deconav.sim import BatchSim
from deconav.sim.kernels import clearance_many
from deconav.sim.world import WorldSpec


class LidarTracker:
    """Tracks of moving obstacles from successive scans of one robot.

    Args:
        world: the known map (its clearance field) and lidar range; the disc radius defaults to
            the largest of its moving obstacles (0.15 m if it has none).
        dt: the default time between updates (s), when scans carry no stamp.
        radius: the radius reported for every track (m); None: from ``world``.
        static_tolerance: returns within this distance of the map are the map's (m), plus
            four standard deviations of the range noise.
        range_noise: the scanner's range noise, relative (0.01 = 1 % of the range).
        cluster_gap: returns closer than this belong to one obstacle (m).
        gate: farthest a cluster may be from a track's prediction to update it (m).
        max_misses: updates a track survives unseen.
        meas_std: standard deviation of a cluster centre (m).
        accel_std: standard deviation of the obstacles' acceleration (m/s^2).
        confirm: times a track must be seen before it is reported.
    """

    def __init__(
        self,
        world: WorldSpec,
        dt: float = 0.2,
        radius: float | None = None,
        static_tolerance: float = 0.08,
        range_noise: float = 0.01,
        cluster_gap: float = 0.25,
        gate: float = 0.4,
        max_misses: int = 3,
        meas_std: float = 0.04,
        accel_std: float = 1.0,
        confirm: int = 2,
    ):
        sim = BatchSim(world, 1, seed=0)
        self._clear = sim.clear_field
        self._origin = sim.origin
        self._inv_res = 1.0 / sim.res
        self.range_max = world.lidar.range_max
        self.radius = (
            radius if radius is not None else max((d.radius for d in world.discs), default=0.15)
        )
        self.dt = dt
        self.static_tolerance = static_tolerance
        self.range_noise = range_noise
        self.confirm = confirm
        self.cluster_gap = cluster_gap
        self.gate = gate
        self.max_misses = max_misses
        self.meas_var = meas_std**2
        self.accel_var = accel_std**2
        self.reset()

    def reset(self) -> None:
        """Drop every track."""
        self.x = np.zeros((0, 4))  # x, y, vx, vy
        self.P = np.zeros((0, 4, 4))
        self.misses = np.zeros(0, dtype=np.int64)
        self.hits = np.zeros(0, dtype=np.int64)
        self._stamp: float | None = None

    def off_map(self, points: np.ndarray, ranges: np.ndarray | float = 0.0) -> np.ndarray:
        """The mask of world ``points`` ``(k, 2)``, measured at ``ranges``, that the static map
        does not explain."""
        if not len(points):
            return np.zeros(0, dtype=bool)
        clear = clearance_many(
            self._clear, self._origin[0], self._origin[1], self._inv_res,
            np.ascontiguousarray(points[:, 0]), np.ascontiguousarray(points[:, 1]),
        )  # fmt: skip
        return clear > self.static_tolerance + 4.0 * self.range_noise * np.asarray(ranges)

    def detect(self, points: np.ndarray, pose: np.ndarray) -> np.ndarray:
        """Disc centres ``(c, 2)`` in the world from base-frame returns ``(k, 2)`` at ``pose``."""
        x, y, th = pose
        c, s = math.cos(th), math.sin(th)
        world = np.c_[
            x + c * points[:, 0] - s * points[:, 1], y + s * points[:, 0] + c * points[:, 1]
        ]
        world = world[self.off_map(world, np.hypot(points[:, 0], points[:, 1]))]
        if not len(world):
            return np.zeros((0, 2))
        ray = world - (x, y)
        ray /= np.maximum(np.hypot(ray[:, 0], ray[:, 1]), 1e-9)[:, None]
        behind = world + self.radius * ray
        pairs = cKDTree(world).query_pairs(self.cluster_gap, output_type="ndarray")
        n = len(world)
        graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
        count, label = connected_components(graph, directed=False)
        sums = np.zeros((count, 2))
        np.add.at(sums, label, behind)
        return sums / np.bincount(label, minlength=count)[:, None]

    def update(
        self, points: np.ndarray, pose: np.ndarray, stamp: float | None = None
    ) -> np.ndarray:
        """Fold in one scan's returns ``(k, 2)`` (base frame) taken at ``pose`` (x, y, theta).

        Returns the current tracks ``(m, 5)``: ``(x, y, vx, vy, radius)``, world frame.
        """
        dt = self.dt if stamp is None or self._stamp is None else max(stamp - self._stamp, 0.0)
        self._stamp = stamp
        self._predict(dt)
        z = self.detect(np.asarray(points, dtype=np.float64).reshape(-1, 2), pose)
        rows, cols = np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        if len(self.x) and len(z):
            cost = np.hypot(*(self.x[:, None, :2] - z[None]).transpose(2, 0, 1))
            rows, cols = linear_sum_assignment(np.where(cost <= self.gate, cost, 1e6))
            ok = cost[rows, cols] <= self.gate
            rows, cols = rows[ok], cols[ok]
        self._correct(rows, z[cols])
        seen = np.zeros(len(self.x), dtype=bool)
        seen[rows] = True
        self.misses = np.where(seen, 0, self.misses + 1)
        self.hits = np.where(seen, self.hits + 1, self.hits)
        fresh = np.setdiff1d(np.arange(len(z)), cols)
        self._start(z[fresh])
        far = np.hypot(*(self.x[:, :2] - np.asarray(pose)[:2]).T) - self.radius > self.range_max
        keep = (self.misses <= self.max_misses) & ~far
        self.x, self.P = self.x[keep], self.P[keep]
        self.misses, self.hits = self.misses[keep], self.hits[keep]
        return self.tracks()

    @property
    def confirmed(self) -> np.ndarray:
        """Which of the internal tracks are reported (seen ``confirm`` times)."""
        return self.hits >= self.confirm

    def tracks(self) -> np.ndarray:
        """The confirmed tracks ``(m, 5)``: ``(x, y, vx, vy, radius)``."""
        x = self.x[self.confirmed]
        return np.c_[x, np.full(len(x), self.radius)]

    def _predict(self, dt: float) -> None:
        if not len(self.x):
            return
        F = np.eye(4)
        F[0, 2] = F[1, 3] = dt
        g = np.array([0.5 * dt * dt, 0.5 * dt * dt, dt, dt])
        Q = np.zeros((4, 4))
        for a, b in ((0, 0), (0, 2), (2, 0), (2, 2)):  # per axis: [[dt^4/4, dt^3/2], [., dt^2]]
            Q[a, b] = Q[a + 1, b + 1] = g[a] * g[b] * self.accel_var
        self.x = self.x @ F.T
        self.P = F @ self.P @ F.T + Q

    def _correct(self, rows: np.ndarray, z: np.ndarray) -> None:
        if not len(rows):
            return
        P = self.P[rows]
        S = P[:, :2, :2] + self.meas_var * np.eye(2)
        K = P[:, :, :2] @ np.linalg.inv(S)
        self.x[rows] += (K @ (z - self.x[rows, :2])[..., None])[..., 0]
        self.P[rows] = P - K @ P[:, :2, :]

    def _start(self, z: np.ndarray) -> None:
        if not len(z):
            return
        x = np.c_[z, np.zeros((len(z), 2))]
        P = np.tile(np.diag([self.meas_var, self.meas_var, 0.3**2, 0.3**2]), (len(z), 1, 1))
        self.x, self.P = np.r_[self.x, x], np.r_[self.P, P]
        self.misses = np.r_[self.misses, np.zeros(len(z), dtype=np.int64)]
        self.hits = np.r_[self.hits, np.ones(len(z), dtype=np.int64)]
