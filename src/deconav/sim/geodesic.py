"""Geodesic (shortest drivable path) distance to a goal, by fast marching (scikit-fmm).

The robot's centre must stay ``clearance`` from obstacles, so the drivable set is the grid with
obstacles inflated by that much; the geodesic distance from the goal over it is the length of the
shortest collision-free path, up to the grid's discretisation. Used for the optimal path length L*
of the path-difference ratio (Fig. 11-12) and as an optional shaping potential that, unlike the
straight-line distance, has no local minima behind walls.

>>> field = GeodesicField(grid, clearance=0.2, resolution=0.05)
>>> field.compute(goal_x, goal_y)                 # a distance map, ~1 ms on a 5 m room
>>> field.lookup(dist_map, xs, ys)                # metres to the goal from world points
"""

from __future__ import annotations

import numpy as np
import skfmm
from scipy import ndimage

from deconav.sim.grid import OccupancyGrid
from deconav.sim.limits import MAX_MAP_CELLS, check_at_most


class GeodesicField:
    """Fast-marching distance maps to arbitrary goals on one static map.

    Args:
        grid: the occupancy grid.
        clearance: inflate obstacles by this (the robot's collision radius).
        resolution: cell size of the marching grid (coarser is faster; None = the map's).
    """

    def __init__(self, grid: OccupancyGrid, clearance: float, resolution: float | None = None):
        res = float(resolution or grid.resolution)
        x0, x1, y0, y1 = grid.extent
        cols = max(2, int(round((x1 - x0) / res)))
        rows = max(2, int(round((y1 - y0) / res)))
        check_at_most(
            rows * cols, MAX_MAP_CELLS, None, "geodesic_resolution",
            f"cells of the distance field at {res} m",
        )  # fmt: skip
        self.res = res
        self.origin = (x0, y0)
        self.shape = (rows, cols)
        xs = x0 + (np.arange(cols) + 0.5) * res
        ys = y0 + (np.arange(rows) + 0.5) * res
        self.X, self.Y = np.meshgrid(xs, ys)
        r, c = grid.world_to_cell(self.X, self.Y)
        r = np.clip(r, 0, grid.shape[0] - 1)
        c = np.clip(c, 0, grid.shape[1] - 1)
        self.blocked = grid.clearance[r, c] < clearance
        if self.blocked.all():
            raise ValueError("no drivable cell: the map is fully blocked at this clearance")
        # Blocked cells take the value of their nearest drivable cell plus the distance to it,
        # so lookups just inside an inflated obstacle (a robot touching it) stay meaningful.
        dist, idx = ndimage.distance_transform_edt(self.blocked, return_indices=True)
        self._blocked_flat = np.flatnonzero(self.blocked)
        self._nearest_flat = np.ravel_multi_index(tuple(idx), self.shape).ravel()[
            self._blocked_flat
        ]
        self._near_d = (dist * res).ravel()[self._blocked_flat]

    def compute(self, gx: float, gy: float) -> np.ndarray:
        """Distance map (metres, float32, ``shape``) from every cell to the goal ``(gx, gy)``.

        Cells cut off from the goal get ``inf``.
        """
        straight = np.hypot(self.X - gx, self.Y - gy)
        phi = straight - 0.75 * self.res
        if (phi >= 0).all():  # the goal between cell centres: make sure a zero contour exists
            phi = phi - phi.min() - 1e-9
        d = skfmm.distance(np.ma.MaskedArray(phi, self.blocked), dx=self.res)
        field = np.where(np.ma.getmaskarray(d), np.inf, np.ma.getdata(d))
        field = np.where(phi < 0, straight, field + 0.75 * self.res)
        flat = field.reshape(-1)  # blocked cells: their nearest drivable cell's value + distance
        flat[self._blocked_flat] = flat[self._nearest_flat] + self._near_d
        return field.astype(np.float32)

    def lookup(self, field: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Bilinear interpolation of one distance map at world points (clamped to the map)."""
        return _bilinear(field[None], np.zeros(np.shape(x), np.int64), x, y, self.origin, self.res)

    def lookup_many(self, fields: np.ndarray, which: np.ndarray, x, y) -> np.ndarray:
        """``fields[which[i]]`` at ``(x[i], y[i])`` for every i (one map per environment)."""
        return _bilinear(fields, which, x, y, self.origin, self.res)


def _bilinear(fields, which, x, y, origin, res) -> np.ndarray:
    rows, cols = fields.shape[1:]
    fx = np.clip((np.asarray(x, dtype=float) - origin[0]) / res - 0.5, 0.0, cols - 1.000001)
    fy = np.clip((np.asarray(y, dtype=float) - origin[1]) / res - 0.5, 0.0, rows - 1.000001)
    c0 = fx.astype(np.int64)
    r0 = fy.astype(np.int64)
    tx, ty = fx - c0, fy - r0
    top = fields[which, r0, c0] * (1 - tx) + fields[which, r0, c0 + 1] * tx
    bot = fields[which, r0 + 1, c0] * (1 - tx) + fields[which, r0 + 1, c0 + 1] * tx
    return top * (1 - ty) + bot * ty
