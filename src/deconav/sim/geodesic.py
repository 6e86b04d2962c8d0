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

from deconav.sim.distance import distance_to_obstacles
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
        self.X, self.Y = self._cell_centres()
        r, c = grid.world_to_cell(self.X, self.Y)
        r = np.clip(r, 0, grid.shape[0] - 1)
        c = np.clip(c, 0, grid.shape[1] - 1)
        self.blocked = grid.clearance[r, c] < clearance
        if self.blocked.all():
            raise ValueError("no drivable cell: the map is fully blocked at this clearance")
        # Blocked cells take the value of their nearest drivable cell plus the distance to it,
        # so lookups just inside an inflated obstacle (a robot touching it) stay meaningful.
        dist, idx = distance_to_obstacles(self.blocked)  # SciPy's transform, bitwise
        self._blocked_flat = np.flatnonzero(self.blocked)
        self._nearest_flat = np.ravel_multi_index(tuple(idx), self.shape).ravel()[
            self._blocked_flat
        ]
        self._near_d = (dist * res).ravel()[self._blocked_flat]
        #: Distance maps computed ahead, by goal (:meth:`keep`): an evaluation's floor worker
        #: computes its episode's, so that ``compute`` finds them.
        self.kept: dict[tuple[float, float], np.ndarray] = {}

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k not in ("X", "Y")}  # rebuilt

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.X, self.Y = self._cell_centres()

    def _cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """World ``(X, Y)`` of every marching cell's centre, ``shape`` each."""
        (x0, y0), res, (rows, cols) = self.origin, self.res, self.shape
        return np.meshgrid(x0 + (np.arange(cols) + 0.5) * res, y0 + (np.arange(rows) + 0.5) * res)

    def keep(self, gx: float, gy: float) -> None:
        """Compute the map to goal ``(gx, gy)`` now and keep it for :meth:`compute`."""
        self.kept[(float(gx), float(gy))] = self.compute(gx, gy)

    def compute(self, gx: float, gy: float, within: float = 0.0) -> np.ndarray:
        """Distance map (metres, float32, ``shape``) from every cell to the goal ``(gx, gy)``.

        Cells cut off from the goal get ``inf``. ``within`` > 0: march only about this far
        (m) from the goal; the cells not reached get ``inf``, the others their value of the
        whole march, bitwise (fast marching freezes cells in order of distance: this stops it
        early, and every cell up to ``within - res`` is reached). A map kept for this goal
        (:meth:`keep`) is returned as a copy: the same values.
        """
        kept = self.kept.get((float(gx), float(gy))) if within == 0.0 else None
        if kept is not None:
            return kept.copy()
        straight = np.hypot(self.X - gx, self.Y - gy)
        phi = straight - 0.75 * self.res
        if (phi >= 0).all():  # the goal between cell centres: make sure a zero contour exists
            phi = phi - phi.min() - 1e-9
        d = skfmm.distance(np.ma.MaskedArray(phi, self.blocked), dx=self.res, narrow=within)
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


class GeodesicBank:
    """The distance-to-goal maps of N environments, each on its own :class:`GeodesicField` (one
    object shared where environments share a map), in one padded array ``maps[N, H, W]``.

    Args:
        fields: one field per environment, all of one resolution.
    """

    def __init__(self, fields: list[GeodesicField]):
        self.fields = list(fields)
        self.res = fields[0].res
        if any(f.res != self.res for f in fields):
            raise ValueError("the fields of one bank need one resolution")
        rows = max(f.shape[0] for f in fields)
        cols = max(f.shape[1] for f in fields)
        self.maps = np.zeros((len(fields), rows, cols), dtype=np.float32)
        self.origin = np.array([f.origin for f in fields], dtype=np.float64)
        self.shape = np.array([f.shape for f in fields], dtype=np.int64)

    def set_field(self, i: int, field: GeodesicField) -> None:
        """Environment ``i`` on ``field`` from now on (its map is recomputed by :meth:`compute`)."""
        if field.res != self.res:
            raise ValueError("the fields of one bank need one resolution")
        rows, cols = field.shape
        if rows > self.maps.shape[1] or cols > self.maps.shape[2]:
            self.resize((max(rows, self.maps.shape[1]), max(cols, self.maps.shape[2])))
        self.fields[i] = field
        self.origin[i] = field.origin
        self.shape[i] = field.shape

    def resize(self, shape: tuple[int, int]) -> None:
        """Pad ``maps`` to at least ``shape`` (a restored state may come from larger maps)."""
        rows, cols = max(shape[0], self.maps.shape[1]), max(shape[1], self.maps.shape[2])
        grown = np.zeros((len(self.fields), rows, cols), dtype=np.float32)
        grown[:, : self.maps.shape[1], : self.maps.shape[2]] = self.maps
        self.maps = grown

    def compute(self, i: int, gx: float, gy: float) -> None:
        """Environment ``i``'s map of the distance to the goal ``(gx, gy)``, finite everywhere:
        the cells cut off from the goal (a pocket behind clutter or a thin wall, and the wall
        cells nearest it) take the value of their nearest cell that reaches the goal plus the
        distance to it, so a robot touching that wall reads a potential from its own side, not
        ``inf`` (an infinite shaping reward, a NaN path hint)."""
        field = self.fields[i].compute(gx, gy)
        cut = np.isinf(field)
        if cut.any():
            dist, (r, c) = distance_to_obstacles(cut)
            field = np.where(cut, field[r, c] + (dist * self.res).astype(np.float32), field)
        self.maps[i, : field.shape[0], : field.shape[1]] = field

    def lookup(self, which: np.ndarray, x, y) -> np.ndarray:
        """Environment ``which[k]``'s distance at ``(x[k], y[k])``, bilinear, clamped to its map."""
        which = np.asarray(which)
        o, shape = self.origin[which], self.shape[which]
        return _bilinear(self.maps, which, x, y, (o[:, 0], o[:, 1]), self.res, shape)


def _bilinear(fields, which, x, y, origin, res, shape=None) -> np.ndarray:
    rows, cols = fields.shape[1:] if shape is None else (shape[:, 0], shape[:, 1])
    fx = np.clip((np.asarray(x, dtype=float) - origin[0]) / res - 0.5, 0.0, cols - 1.000001)
    fy = np.clip((np.asarray(y, dtype=float) - origin[1]) / res - 0.5, 0.0, rows - 1.000001)
    c0 = fx.astype(np.int64)
    r0 = fy.astype(np.int64)
    tx, ty = fx - c0, fy - r0
    top = fields[which, r0, c0] * (1 - tx) + fields[which, r0, c0 + 1] * tx
    bot = fields[which, r0 + 1, c0] * (1 - tx) + fields[which, r0 + 1, c0 + 1] * tx
    return top * (1 - ty) + bot * ty
