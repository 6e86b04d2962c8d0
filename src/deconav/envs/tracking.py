"""A lidar tracker of moving obstacles on a known map: what the models that read obstacle tracks
(``obstacle_tracks``, ``action_lookahead``) need on a robot, from the scan alone.

    returns --> not explained by the map --> clusters --> disc centres --> associated to tracks
            --> constant-velocity Kalman filter per track --> (x, y, vx, vy, radius)

* A return is the map's if the static map's clearance at it is below ``static_tolerance`` plus
  four standard deviations of the scanner's range noise (``range_noise`` times the range).
* Returns closer than ``cluster_gap`` to each other form one cluster (single linkage).
* A cluster's centre: the least-squares circle of the disc radius through its returns
  (:func:`fit_disc`), from the mean of the returns pushed ``radius`` along their rays. A cluster
  that no such circle fits (RMS misfit above ``split_rms``) is two discs side by side if its
  returns, split in bearing order into two runs, fit one circle each.
* Clusters are assigned to the tracks' predictions by the Hungarian method on distance, within
  ``gate``; an unassigned cluster starts a track (velocity 0, uncertain); a track unseen for more
  than ``max_misses`` updates (occluded, or gone) or predicted beyond the lidar's range is dropped.
* Each track is a constant-velocity Kalman filter (state x, y, vx, vy; white-acceleration process
  noise ``accel_std``). A centre's covariance: ``meas_std`` squared plus the range noise over
  the cluster's returns. A disc seen by one ray is anywhere within a radius across it: it is
  placed where it blocks none of the scan's other returns' rays (each ray is free up to its
  return), and that set's spread is its covariance (:func:`place_by_free_rays`). Rays with no
  return say nothing: on a robot that may be a dropout (a dark coat, a glint).

Positions are in the frame of the pose given to :meth:`LidarTracker.update` (the map's).

One home for both users: :class:`TrackerBatch` runs one tracker per environment of a
:class:`~deconav.envs.core.NavCore` on that environment's own scan (the env option
``obstacle_source: tracker``, so a model trains on what it will see on a robot), and
:class:`~deconav.deploy.navigator.Navigator` runs one on a robot's scan.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.optimize import linear_sum_assignment

from deconav.sim import BatchSim
from deconav.sim.kernels import clearance_at, clearance_many
from deconav.sim.world import WorldSpec

__all__ = ["LidarTracker", "TrackerBatch"]


@njit(cache=True)
def _cluster_labels(points, gap):
    """Single-linkage clusters of ``points (k, 2)`` (closer than ``gap``: one cluster): each
    point's cluster, numbered in the order of their first point, and the number of clusters.
    A scan has at most a few hundred returns, so the k^2 pairs are cheaper than a k-d tree and
    a sparse graph (0.6 ms a call in SciPy)."""
    k = points.shape[0]
    parent = np.arange(k)
    gap2 = gap * gap
    for a in range(k):
        for b in range(a + 1, k):
            dx = points[a, 0] - points[b, 0]
            dy = points[a, 1] - points[b, 1]
            if dx * dx + dy * dy < gap2:
                ra, rb = a, b
                while parent[ra] != ra:
                    ra = parent[ra]
                while parent[rb] != rb:
                    rb = parent[rb]
                if ra != rb:
                    parent[max(ra, rb)] = min(ra, rb)  # the root is the cluster's first point
    root_label = np.full(k, -1)
    label = np.empty(k, dtype=np.int64)
    c = 0
    for a in range(k):
        r = a
        while parent[r] != r:
            r = parent[r]
        if root_label[r] < 0:
            root_label[r] = c
            c += 1
        label[a] = root_label[r]
    return label, c


@njit(cache=True)
def fit_disc(points, cx, cy, radius, iterations=8):
    """The centre of a circle of known ``radius`` through ``points (k, 2)``, from ``(cx, cy)``:
    least squares on the distances, ``min sum (|p - c| - radius)^2`` (damped Gauss-Newton).

    Why: a disc's returns lie on its near arc, so a return pushed ``radius`` along its ray
    overshoots the centre by ``radius (1 - cos phi)`` at ``phi`` off the line of sight; the
    mean of the pushed returns lies beyond the disc, on the side that lets a robot pass too
    close. One return (or a degenerate arc) leaves the damped direction at the start; a fit
    that wanders more than ``radius`` from it (returns not of a disc: clutter missing from
    the map) keeps the start."""
    x, y = cx, cy
    damping = 1e-6
    for _ in range(iterations):
        a00 = a01 = a11 = b0 = b1 = 0.0
        for i in range(points.shape[0]):
            dx, dy = x - points[i, 0], y - points[i, 1]
            d = max(math.hypot(dx, dy), 1e-9)
            jx, jy, e = dx / d, dy / d, d - radius
            a00 += jx * jx
            a01 += jx * jy
            a11 += jy * jy
            b0 += jx * e
            b1 += jy * e
        a00 += damping
        a11 += damping
        det = a00 * a11 - a01 * a01
        sx, sy = (a11 * b0 - a01 * b1) / det, (a00 * b1 - a01 * b0) / det
        x, y = x - sx, y - sy
        if sx * sx + sy * sy < 1e-24:
            break
    if math.hypot(x - cx, y - cy) > radius:
        return cx, cy
    return x, y


@njit(cache=True)
def _seen_through(cx, cy, radius, sensor, ends, tolerance):
    """Whether a ray's segment ``sensor -> ends[e]`` (shortened by ``tolerance``) enters the disc
    of ``radius`` at ``(cx, cy)`` deeper than ``tolerance``: that ray would have returned from
    the disc, so the disc is not there."""
    for e in range(ends.shape[0]):
        ex, ey = ends[e, 0] - sensor[0], ends[e, 1] - sensor[1]
        length = math.hypot(ex, ey)
        if length <= tolerance:
            continue
        scale = (length - tolerance) / length
        ex, ey = ex * scale, ey * scale
        t = ((cx - sensor[0]) * ex + (cy - sensor[1]) * ey) / (ex * ex + ey * ey)
        t = min(max(t, 0.0), 1.0)
        if math.hypot(sensor[0] + t * ex - cx, sensor[1] + t * ey - cy) < radius - tolerance:
            return True
    return False


@njit(cache=True)
def place_by_free_rays(hit, sensor, ends, radius, tolerance, samples=41):
    """The centre of a disc of ``radius`` that one ray, from ``sensor``, hit at ``hit`` (world
    frame), and its covariance ``(2, 2)``, given the scan's returns ``ends (n, 2)``: each ray's
    segment ``sensor -> end`` is free, so the disc blocks none of them.

    Why: one return leaves the centre anywhere within a radius to either side of its ray, but a
    neighbouring ray that passed the disc says on which side it is not. The centre is sampled
    with the ray's offset ``b`` uniform in ``(-radius, radius)``, ``c = hit + sqrt(r^2 - b^2) u
    + b n``; the samples whose disc a segment (shortened by ``tolerance``) enters deeper than
    ``tolerance`` are dropped; mean and covariance of the rest. With none left (a disc larger
    than ``radius``, or no disc), the unconstrained samples.
    """
    ux, uy = hit[0] - sensor[0], hit[1] - sensor[1]
    d = max(math.hypot(ux, uy), 1e-9)
    ux, uy = ux / d, uy / d
    # Every sample lies one radius from the hit, so a segment farther than two radii from the
    # hit enters none of their discs: test only the others (the same answers, a few rays).
    near = np.zeros(ends.shape[0], dtype=np.bool_)
    for e in range(ends.shape[0]):
        near[e] = _seen_through(hit[0], hit[1], 2.0 * radius + 1e-9, sensor, ends[e : e + 1],
                                tolerance)  # fmt: skip
    ends = ends[near]
    cs = np.empty((samples, 2))
    keep = np.ones(samples, dtype=np.bool_)
    for k in range(samples):
        b = radius * (-1.0 + (2.0 * k + 1.0) / samples)
        depth = math.sqrt(radius * radius - b * b)
        cx, cy = hit[0] + depth * ux - b * uy, hit[1] + depth * uy + b * ux
        cs[k, 0], cs[k, 1] = cx, cy
        keep[k] = not _seen_through(cx, cy, radius, sensor, ends, tolerance)
    if not keep.any():
        keep[:] = True
    mine = cs[keep]
    mean = np.empty(2)
    mean[0], mean[1] = mine[:, 0].mean(), mine[:, 1].mean()
    cov = np.zeros((2, 2))
    for k in range(mine.shape[0]):
        dx, dy = mine[k, 0] - mean[0], mine[k, 1] - mean[1]
        cov[0, 0] += dx * dx
        cov[0, 1] += dx * dy
        cov[1, 1] += dy * dy
    cov /= mine.shape[0]
    cov[1, 0] = cov[0, 1]
    # A sample stands for a slice of offsets 2r/samples wide: its own spread across the ray.
    w2 = (2.0 * radius / samples) ** 2 / 12.0
    cov[0, 0] += w2 * uy * uy
    cov[0, 1] -= w2 * ux * uy
    cov[1, 0] -= w2 * ux * uy
    cov[1, 1] += w2 * ux * ux
    return mean, cov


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
        meas_std: standard deviation of a fitted centre (m), before the range noise.
        accel_std: standard deviation of the obstacles' acceleration (m/s^2).
        velocity_std: standard deviation of a new track's velocity (m/s), which starts at 0.
        confirm: times a track must be seen before it is reported.
        sensor: the scanner's position in the robot's base frame (m), where the rays start.
        split_rms: a cluster whose returns miss the fitted circle by more than this (RMS, m,
            plus two standard deviations of the range noise) is two discs if a split fits.
        clutter_rms: a cluster that neither one disc nor a split into two fits within this
            (RMS, m, plus two standard deviations of the range noise) is not a mover but
            something the map lacks (a pallet, a sheet: a site's clutter on its known plan),
            and is not tracked; None: every cluster is tracked (a map that has everything).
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
        velocity_std: float = 0.3,
        confirm: int = 2,
        sensor: tuple[float, float] = (0.0, 0.0),
        split_rms: float = 0.015,
        clutter_rms: float | None = None,
    ):
        sim = BatchSim(world, 1, seed=0)
        self.set_map(sim.clear_field, sim.origin, sim.res)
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
        self.velocity_var = velocity_std**2
        self.sensor = np.asarray(sensor, dtype=np.float64)
        self.split_rms = split_rms
        self.clutter_rms = math.inf if clutter_rms is None else clutter_rms
        self.reset()

    def set_map(self, clear: np.ndarray, origin, resolution: float) -> None:
        """The static map whose returns are not tracked: its clearance field (m, float32),
        the ``(x, y)`` of its corner cell's corner and its cell size (m)."""
        self._clear = np.ascontiguousarray(clear, dtype=np.float32)
        self._origin = np.asarray(origin, dtype=np.float64)
        self._inv_res = 1.0 / float(resolution)

    def reset(self) -> None:
        """Drop every track."""
        self.x = np.zeros((0, 4))  # x, y, vx, vy
        self.P = np.zeros((0, 4, 4))
        self.misses = np.zeros(0, dtype=np.int64)
        self.hits = np.zeros(0, dtype=np.int64)
        self.last_stamp: float | None = None  # of the last update's scan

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
        return self.measure(points, pose)[0]

    def measure(self, points: np.ndarray, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Disc centres ``(c, 2)`` from base-frame returns ``(k, 2)`` at ``pose``, and their
        covariances ``(c, 2, 2)``: ``meas_std`` squared plus the range noise at the disc's range
        over the cluster's returns. A disc seen by one ray is anywhere within a radius to either
        side of it: it is placed where it blocks none of the other returns' rays
        (:func:`place_by_free_rays`), and that spread is added to its covariance."""
        pose = np.asarray(pose, dtype=np.float64)
        points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        z, count = detect_discs(
            points, pose, self._clear, self._origin[0], self._origin[1],
            self._inv_res, self.static_tolerance, 4.0 * self.range_noise, self.radius,
            self.cluster_gap, self.split_rms, self.clutter_rms,
        )  # fmt: skip
        ray = z - pose[:2]
        rng = np.maximum(np.hypot(ray[:, 0], ray[:, 1]), 1e-9)
        var = self.meas_var + (self.range_noise * rng) ** 2 / count
        cov = var[:, None, None] * np.eye(2)
        if np.any(count == 1):
            c, s = math.cos(pose[2]), math.sin(pose[2])
            rot = np.array([[c, -s], [s, c]])
            sensor, ends = pose[:2] + rot @ self.sensor, pose[:2] + points @ rot.T
            _place_single_ray_discs(z, cov, count, ray, rng, sensor, ends, self.radius,
                                    self.range_noise)  # fmt: skip
        return z, cov

    def update(
        self, points: np.ndarray, pose: np.ndarray, stamp: float | None = None
    ) -> np.ndarray:
        """Fold in one scan's returns ``(k, 2)`` (base frame) taken at ``pose`` (x, y, theta).

        Returns the current tracks ``(m, 5)``: ``(x, y, vx, vy, radius)``, world frame.
        """
        dt = (
            self.dt
            if stamp is None or self.last_stamp is None
            else max(stamp - self.last_stamp, 0.0)
        )
        self.last_stamp = stamp
        pose = np.asarray(pose, dtype=np.float64)
        kalman_predict(self.x, self.P, dt, self.accel_var)
        z, cov = self.measure(points, pose)
        rows, cols = np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        if len(self.x) and len(z):
            cost = np.hypot(*(self.x[:, None, :2] - z[None]).transpose(2, 0, 1))
            rows, cols = linear_sum_assignment(np.where(cost <= self.gate, cost, 1e6))
            ok = cost[rows, cols] <= self.gate
            rows, cols = rows[ok].astype(np.int64), cols[ok].astype(np.int64)
        self.x, self.P, self.misses, self.hits = kalman_update(
            self.x, self.P, self.misses, self.hits, z, rows, cols, cov, pose,
            self.radius, self.range_max, self.max_misses, self.velocity_var,
        )  # fmt: skip
        return self.tracks()

    @property
    def confirmed(self) -> np.ndarray:
        """Which of the internal tracks are reported (seen ``confirm`` times)."""
        return self.hits >= self.confirm

    def tracks(self) -> np.ndarray:
        """The confirmed tracks ``(m, 5)``: ``(x, y, vx, vy, radius)``."""
        x = self.x[self.confirmed]
        out = np.empty((len(x), 5))
        out[:, :4], out[:, 4] = x, self.radius
        return out


# The tracker's arithmetic, compiled: in NumPy one update of a few tracks is some fifty small
# array operations (0.6 ms), paid per environment and step when training on tracker output.


@njit(cache=True)
def detect_discs(points, pose, clear, ox, oy, inv_res, tolerance, noise4, radius, gap,
                 split_rms, clutter_rms):  # fmt: skip
    """Disc centres ``(c, 2)`` in the world from base-frame returns ``points (k, 2)`` at
    ``pose``, and the returns of each ``(c,)``: the returns whose static-map clearance exceeds
    ``tolerance + noise4 * range``, clustered (:func:`_cluster_labels`), each cluster's centre
    fitted (:func:`fit_disc`), or two if it is two discs (:func:`_split_cluster`, misfit limit
    ``split_rms`` plus two standard deviations of the range noise); a cluster whose best fit
    misses by more than ``clutter_rms`` (plus the same) is left out."""
    k = points.shape[0]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    world = np.empty((k, 2))
    behind = np.empty((k, 2))
    n = 0
    for a in range(k):
        px, py = points[a, 0], points[a, 1]
        wx = pose[0] + c * px - s * py
        wy = pose[1] + s * px + c * py
        r = math.hypot(px, py)
        if clearance_at(clear, ox, oy, inv_res, wx, wy) <= tolerance + noise4 * r:
            continue  # the map's
        d = max(math.hypot(wx - pose[0], wy - pose[1]), 1e-9)
        world[n, 0], world[n, 1] = wx, wy
        behind[n, 0] = wx + radius * (wx - pose[0]) / d
        behind[n, 1] = wy + radius * (wy - pose[1]) / d
        n += 1
    label, count = _cluster_labels(world[:n], gap)
    out = np.zeros((2 * count, 2))
    size = np.zeros(2 * count)
    m = 0
    for j in range(count):
        mine = label[:n] == j
        pts, pushed = world[:n][mine], behind[:n][mine]
        d = math.hypot(pts[0, 0] - pose[0], pts[0, 1] - pose[1])
        noise2 = 0.5 * noise4 * d
        found = _split_cluster(pts, pushed, pose, radius, split_rms + noise2)
        if found[0, 3] > clutter_rms + noise2:
            continue  # no disc: what the map lacks
        for q in range(found.shape[0]):
            out[m, 0], out[m, 1], size[m] = found[q, 0], found[q, 1], found[q, 2]
            m += 1
    return out[:m].copy(), size[:m].copy()


@njit(cache=True)
def _place_single_ray_discs(z, cov, count, ray, rng, sensor, ends, radius, range_noise):
    """:func:`place_by_free_rays` for every centre ``z`` seen by one return (``count``), in
    place: its centre, and its spread added to ``cov``."""
    hit = np.empty(2)
    for j in range(z.shape[0]):
        if count[j] != 1:
            continue
        for a in range(2):
            hit[a] = z[j, a] - radius * ray[j, a] / rng[j]
        tol = 0.005 + 3.0 * range_noise * rng[j]
        mean, extra = place_by_free_rays(hit, sensor, ends, radius, tol)
        z[j, 0], z[j, 1] = mean[0], mean[1]
        cov[j] += extra


@njit(cache=True)
def _fit_rms(pts, pushed, radius):
    """The fitted centre of returns ``pts`` (from the mean of ``pushed``) and the RMS of their
    distances' misfit to the radius."""
    cx, cy = fit_disc(pts, pushed[:, 0].mean(), pushed[:, 1].mean(), radius)
    sse = 0.0
    for i in range(pts.shape[0]):
        e = math.hypot(pts[i, 0] - cx, pts[i, 1] - cy) - radius
        sse += e * e
    return cx, cy, math.sqrt(sse / pts.shape[0])


@njit(cache=True)
def _split_cluster(pts, pushed, pose, radius, rms_limit):
    """The discs ``(d, 4)`` (centre, returns, RMS misfit of the fit) of one cluster: one, or
    two when no circle of the radius fits its returns (RMS misfit above ``rms_limit``) and a
    split of the returns in bearing order into two runs fits each run within it (two discs
    whose returns touch; both rows carry the worse misfit)."""
    cx, cy, rms = _fit_rms(pts, pushed, radius)
    k = pts.shape[0]
    one = np.array([[cx, cy, float(k), rms]])
    if rms <= rms_limit or k < 2:
        return one
    base = math.atan2(pts[0, 1] - pose[1], pts[0, 0] - pose[0])
    bearing = np.empty(k)
    for i in range(k):
        b = math.atan2(pts[i, 1] - pose[1], pts[i, 0] - pose[0]) - base
        bearing[i] = (b + math.pi) % (2.0 * math.pi) - math.pi
    order = np.argsort(bearing)
    pts, pushed = pts[order], pushed[order]
    best, two = np.inf, one
    for cut in range(1, k):
        ax, ay, ra = _fit_rms(pts[:cut], pushed[:cut], radius)
        bx, by, rb = _fit_rms(pts[cut:], pushed[cut:], radius)
        if ra <= rms_limit and rb <= rms_limit and max(ra, rb) < best:
            best = max(ra, rb)
            two = np.array([[ax, ay, float(cut), best], [bx, by, float(k - cut), best]])
    return two


@njit(cache=True)
def kalman_predict(x, P, dt, accel_var):
    """Every track's constant-velocity prediction ``dt`` ahead, in place: ``x = F x``,
    ``P = F P F^T + Q`` with white-acceleration noise (per axis ``[[dt^4/4, dt^3/2], [., dt^2]]``
    times ``accel_var``)."""
    q = np.array([0.25 * dt**4, 0.5 * dt**3, dt * dt]) * accel_var
    for t in range(x.shape[0]):
        for a in range(2):  # x then y: position a, velocity a + 2
            x[t, a] += dt * x[t, a + 2]
        # P F^T (column a += dt * column a + 2), then F (P F^T) (row a += dt * row a + 2).
        for a in range(2):
            for r in range(4):
                P[t, r, a] += dt * P[t, r, a + 2]
        for a in range(2):
            for col in range(4):
                P[t, a, col] += dt * P[t, a + 2, col]
        for a in range(2):
            P[t, a, a] += q[0]
            P[t, a, a + 2] += q[1]
            P[t, a + 2, a] += q[1]
            P[t, a + 2, a + 2] += q[2]


@njit(cache=True)
def kalman_update(x, P, misses, hits, z, rows, cols, cov, pose, radius, range_max,
                  max_misses, velocity_var):  # fmt: skip
    """Tracks ``rows`` corrected by the position measurements ``z[cols]`` (covariances
    ``cov[cols]``), one new track per unassigned measurement (velocity 0 of variance
    ``velocity_var``), and the tracks unseen for more than ``max_misses`` updates or predicted
    beyond the lidar's range dropped. Returns the new ``(x, P, misses, hits)``: the surviving
    tracks in order, then the new ones."""
    m, nz = x.shape[0], z.shape[0]
    seen = np.zeros(m, dtype=np.bool_)
    used = np.zeros(nz, dtype=np.bool_)
    for q in range(rows.shape[0]):
        t, j = rows[q], cols[q]
        seen[t] = used[j] = True
        s00, s01 = P[t, 0, 0] + cov[j, 0, 0], P[t, 0, 1] + cov[j, 0, 1]
        s10, s11 = P[t, 1, 0] + cov[j, 1, 0], P[t, 1, 1] + cov[j, 1, 1]
        det = s00 * s11 - s01 * s10
        i00, i01, i10, i11 = s11 / det, -s01 / det, -s10 / det, s00 / det
        K = np.empty((4, 2))
        for r in range(4):
            K[r, 0] = P[t, r, 0] * i00 + P[t, r, 1] * i10
            K[r, 1] = P[t, r, 0] * i01 + P[t, r, 1] * i11
        e0, e1 = z[j, 0] - x[t, 0], z[j, 1] - x[t, 1]
        top = P[t, :2, :].copy()
        for r in range(4):
            x[t, r] += K[r, 0] * e0 + K[r, 1] * e1
            for col in range(4):
                P[t, r, col] -= K[r, 0] * top[0, col] + K[r, 1] * top[1, col]
    total = m + nz - rows.shape[0]
    nx, nP = np.empty((total, 4)), np.empty((total, 4, 4))
    nm, nh = np.empty(total, dtype=np.int64), np.empty(total, dtype=np.int64)
    n = 0
    for t in range(m + nz):
        if t < m:
            miss, hit = (0, hits[t] + 1) if seen[t] else (misses[t] + 1, hits[t])
            nx[n], nP[n] = x[t], P[t]
        elif not used[t - m]:
            miss, hit = 0, 1
            nx[n, 0], nx[n, 1], nx[n, 2], nx[n, 3] = z[t - m, 0], z[t - m, 1], 0.0, 0.0
            nP[n] = 0.0
            nP[n, :2, :2] = cov[t - m]
            nP[n, 2, 2] = nP[n, 3, 3] = velocity_var
        else:
            continue
        far = math.hypot(nx[n, 0] - pose[0], nx[n, 1] - pose[1]) - radius > range_max
        if miss <= max_misses and not far:
            nm[n], nh[n] = miss, hit
            n += 1
    return nx[:n].copy(), nP[:n].copy(), nm[:n].copy(), nh[:n].copy()


class TrackerBatch:
    """One :class:`LidarTracker` per environment of a batch, fed each environment's own lidar
    beams: the moving obstacles as a robot's tracker reports them, in the layout of
    :class:`~deconav.sim.BatchSim`'s discs (``disc_pos``, ``disc_vel``, ``disc_radius``,
    ``disc_active``), so that the observation reads either through the same code.

    A beam is a return when it reads less than the lidar's range (the simulator reports no
    return as ``range_max``, a robot's driver as ``inf``: :func:`deconav.deploy.simfeed.sim_scan`),
    and each update is stamped ``steps * dt`` as the navigator's scans are in
    :func:`deconav.deploy.simfeed.drive_episodes`, so the two track identically.

    Args:
        world: the known map, the lidar (beams, range) and the discs' radius (see
            :class:`LidarTracker`); an environment may be given its own map (:meth:`set_map`).
        num_envs: environments (one tracker each).
        dt: the control period (s).
        **tracker: further :class:`LidarTracker` arguments (``radius``, ``clutter_rms``).
    """

    def __init__(self, world: WorldSpec, num_envs: int, dt: float, **tracker):
        self.trackers = [LidarTracker(world, dt, **tracker) for _ in range(num_envs)]
        self.dt = dt
        lidar = world.lidar
        self.range_min, self.range_max = lidar.range_min, lidar.range_max
        angles = np.arange(lidar.beams) * (2.0 * math.pi / lidar.beams)  # as a LaserScan's rays
        self._cos, self._sin = np.cos(angles), np.sin(angles)
        self._tracks = [np.zeros((0, 5)) for _ in range(num_envs)]
        self._report()

    def set_map(self, i: int, clear: np.ndarray, origin, resolution: float) -> None:
        """Environment ``i``'s known map (:meth:`LidarTracker.set_map`), from its next scan."""
        self.trackers[i].set_map(clear, origin, resolution)

    def reset(self, rows: np.ndarray) -> None:
        """Drop the tracks of environments ``rows`` (their new episodes)."""
        for i in rows:
            self.trackers[i].reset()
            self._tracks[i] = np.zeros((0, 5))
        self._report()

    def update(
        self, rows: np.ndarray, ranges: np.ndarray, pose: np.ndarray, steps: np.ndarray
    ) -> None:
        """Fold in the scans of environments ``rows``: ``ranges (N, beams)`` at ``pose (N, 3)``
        after ``steps (N,)`` control periods of their episodes."""
        for i in rows:
            r = ranges[i].astype(np.float64)
            hit = (r >= self.range_min) & (r < self.range_max)
            points = np.empty((int(hit.sum()), 2))
            points[:, 0], points[:, 1] = r[hit] * self._cos[hit], r[hit] * self._sin[hit]
            pose_i = np.array(pose[i], dtype=np.float64)
            self._tracks[i] = self.trackers[i].update(points, pose_i, float(steps[i]) * self.dt)
        self._report()

    def _report(self) -> None:
        """The confirmed tracks as ``BatchSim``'s disc arrays, padded with inactive rows."""
        n, k = len(self._tracks), max((len(t) for t in self._tracks), default=0)
        self.disc_pos, self.disc_vel = np.zeros((n, k, 2)), np.zeros((n, k, 2))
        self.disc_active = np.zeros((n, k), dtype=bool)
        for i, t in enumerate(self._tracks):
            self.disc_pos[i, : len(t)], self.disc_vel[i, : len(t)] = t[:, 0:2], t[:, 2:4]
            self.disc_active[i, : len(t)] = True
        radius = self.trackers[0].radius if self.trackers else 0.0
        self.disc_radius = np.full((n, k), radius)  # per environment, as BatchSim's

    _STATE = ("x", "P", "misses", "hits")

    def get_state(self) -> dict[str, np.ndarray]:
        """Every tracker's tracks, concatenated with their environment (``owner``), and the
        stamps of their last scans (NaN: none yet); restore with :meth:`set_state`."""
        t = self.trackers
        state = {k: np.concatenate([getattr(tr, k) for tr in t]) for k in self._STATE}
        state["owner"] = np.repeat(np.arange(len(t)), [len(tr.x) for tr in t])
        state["stamp"] = np.array(
            [math.nan if tr.last_stamp is None else tr.last_stamp for tr in t]
        )
        return state

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        """Continue exactly where :meth:`get_state` was taken (the same number of trackers)."""
        owner, stamp = np.asarray(state["owner"]), np.asarray(state["stamp"], dtype=np.float64)
        if stamp.shape != (len(self.trackers),):
            raise ValueError(f"state tracker.stamp: shape {stamp.shape}, expected "
                             f"({len(self.trackers)},)")  # fmt: skip
        for i, tr in enumerate(self.trackers):
            mine = owner == i
            for k in self._STATE:
                setattr(tr, k, np.array(state[k])[mine].astype(getattr(tr, k).dtype))
            tr.last_stamp = None if math.isnan(stamp[i]) else float(stamp[i])
            self._tracks[i] = tr.tracks()
        self._report()
