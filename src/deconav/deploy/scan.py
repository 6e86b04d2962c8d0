"""A ROS-style laser scan, resampled conservatively onto a model's lidar beams.

The scan follows ``sensor_msgs/LaserScan`` and REP 117: ray ``i`` points at
``angle_min + i * angle_increment`` (rad, counter-clockwise, 0 = the scanner's x axis), and

======================================  ==============================================
reading                                 meaning here
======================================  ==============================================
``range_min <= r <= range_max``         a return at ``r``
``+inf`` or ``r > range_max``           no return within range (free out to the model's range_max)
``-inf``                                an object too close to measure (taken as ``range_min``)
``NaN``, ``0`` or ``0 < r < range_min`` invalid: carries no information
======================================  ==============================================

A model reads ``B`` beams, beam ``b`` at ``b * 2 pi / B`` from the robot's heading. Each model
beam takes the **nearest** reading among the rays of its sector (the rays closer in angle to it
than to any other beam): a chair leg between two model beams, seen by one ray of a denser
scanner, is kept. Readings are then clipped to the model's ``[range_min, range_max]``, as the
simulator clips its own. A sector without any ray (the scanner's field of view or resolution
does not cover it) refuses the scan geometry (:class:`ScanGeometryError`); a sector whose rays
are all invalid makes that one scan invalid (:class:`InvalidScan`: the navigator stops).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from deconav.errors import DecoNavError


class ScanGeometryError(DecoNavError):
    """The scanner's field of view or resolution leaves a model beam without any ray."""


class InvalidScan(DecoNavError):
    """One scan carries too little to drive on (a sector of invalid readings only, bad fields)."""


@dataclass
class LaserScan:
    """One scan, as ``sensor_msgs/LaserScan`` carries it.

    Args:
        ranges: one reading per ray (m); see the module docstring for inf, NaN and 0.
        angle_min: angle of the first ray (rad) in the scanner's frame.
        angle_increment: angle between rays (rad), positive counter-clockwise.
        range_min: shortest valid reading of the scanner (m).
        range_max: longest valid reading of the scanner (m).
        stamp: acquisition time (s) for the staleness check, or None not to check.
    """

    ranges: np.ndarray
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    stamp: float | None = None


class ScanResampler:
    """Resamples scans of one geometry onto ``beams`` evenly spaced model beams.

    Args:
        beams: the model's beam count (beam 0 ahead, counter-clockwise, full circle).
        range_min: the model's shortest reading (m): nearer returns are clipped up to it.
        range_max: the model's range (m): no return and farther returns read this.
        laser_pose: ``(x, y, yaw)`` of the scanner in the robot's base frame (m, rad); the
            model's lidar sits at the robot's centre, so an offset scanner's returns are moved
            there (range and bearing from the centre) before they are assigned to sectors.
    """

    def __init__(
        self,
        beams: int,
        range_min: float,
        range_max: float,
        laser_pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ):
        self.beams = int(beams)
        self.range_min, self.range_max = float(range_min), float(range_max)
        self.laser_pose = tuple(float(v) for v in laser_pose)
        if len(self.laser_pose) != 3 or not all(map(math.isfinite, self.laser_pose)):
            raise DecoNavError(f"laser_pose {laser_pose}: expected three finite numbers x, y, yaw")
        self._geometry: tuple | None = None
        self._angles = np.zeros(0)

    def _prepare(self, n: int, angle_min: float, angle_increment: float) -> None:
        """Ray angles of this geometry and the refusal of one that leaves a sector empty."""
        key = (n, angle_min, angle_increment)
        if key == self._geometry:
            return
        if not (math.isfinite(angle_min) and math.isfinite(angle_increment)):
            raise InvalidScan(f"scan: angle_min {angle_min}, angle_increment {angle_increment}")
        if angle_increment == 0.0 and n > 1:
            raise InvalidScan("scan: angle_increment is 0")
        self._angles = angle_min + np.arange(n) * angle_increment
        # Sector of every ray at unit range (an offset scanner's far returns keep their bearing
        # up to the offset; the coverage check uses the bearing at range_max).
        bearing = self._bearing(self._angles, np.full(n, self.range_max))
        covered = np.zeros(self.beams, dtype=bool)
        covered[self._sector(bearing)] = True
        if not covered.all():
            step = 360.0 / self.beams
            missing = np.flatnonzero(~covered)
            fov = math.degrees(abs(angle_increment) * max(n - 1, 0))
            raise ScanGeometryError(
                f"scan: {n} rays from {math.degrees(angle_min):.1f} deg every "
                f"{math.degrees(angle_increment):.3f} deg ({fov:.1f} deg field of view) leave "
                f"{len(missing)} of the model's {self.beams} beams without a ray (first: beam "
                f"{missing[0]} at {missing[0] * step:.1f} deg); the model needs a ray within "
                f"{step / 2:.2f} deg of every beam"
            )
        self._geometry = key

    def _bearing(self, angles: np.ndarray, r: np.ndarray) -> np.ndarray:
        lx, ly, lyaw = self.laser_pose
        if lx == 0.0 and ly == 0.0:
            return angles + lyaw
        return np.arctan2(ly + r * np.sin(angles + lyaw), lx + r * np.cos(angles + lyaw))

    def _sector(self, bearing: np.ndarray) -> np.ndarray:
        """The model beam nearest in angle to each bearing."""
        step = 2.0 * math.pi / self.beams
        return np.floor(bearing / step + 0.5).astype(np.int64) % self.beams

    def __call__(self, scan: LaserScan) -> np.ndarray:
        """The model's ``(beams,)`` float32 ranges; raises :class:`InvalidScan` or
        :class:`ScanGeometryError` (see the module docstring)."""
        r = np.asarray(scan.ranges, dtype=np.float64).reshape(-1)
        if r.size == 0:
            raise InvalidScan("scan: no ranges")
        lo, hi = float(scan.range_min), float(scan.range_max)
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo < hi):
            raise InvalidScan(f"scan: range_min {scan.range_min}, range_max {scan.range_max}")
        self._prepare(r.size, float(scan.angle_min), float(scan.angle_increment))
        no_return = (r == math.inf) | (np.isfinite(r) & (r > hi))
        too_close = r == -math.inf
        hit = np.isfinite(r) & (r >= lo) & (r <= hi)
        usable = hit | no_return | too_close
        dist = np.where(hit, r, np.where(too_close, 0.0, self.range_max))
        lx, ly, _ = self.laser_pose
        if lx or ly:  # returns moved to the robot's centre; no-return rays keep their bearing
            bearing = self._bearing(self._angles, np.where(hit, r, self.range_max))
            centre = np.hypot(*self._point(self._angles, np.where(hit, r, 0.0)))
            dist = np.where(hit, centre, dist)
        else:
            bearing = self._angles + self.laser_pose[2]
        out = np.full(self.beams, np.inf)
        np.minimum.at(out, self._sector(bearing[usable]), dist[usable])
        empty = np.flatnonzero(np.isinf(out))
        if len(empty):
            raise InvalidScan(
                f"scan: every ray of model beam {empty[0]} (of {len(empty)} such beams) is "
                "invalid (NaN, 0 or below range_min)"
            )
        return np.clip(out, self.range_min, self.range_max).astype(np.float32)

    def _point(self, angles: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lx, ly, lyaw = self.laser_pose
        return lx + r * np.cos(angles + lyaw), ly + r * np.sin(angles + lyaw)

    def points(self, scan: LaserScan) -> np.ndarray:
        """The scan's returns (rays with a range in ``[range_min, range_max]``) as ``(k, 2)``
        points in the robot's base frame (x ahead, y left)."""
        r = np.asarray(scan.ranges, dtype=np.float64).reshape(-1)
        self._prepare(r.size, float(scan.angle_min), float(scan.angle_increment))
        hit = np.isfinite(r) & (r >= scan.range_min) & (r <= scan.range_max)
        x, y = self._point(self._angles[hit], r[hit])
        return np.c_[x, y]
