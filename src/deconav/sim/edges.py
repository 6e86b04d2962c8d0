"""The boundary of an occupancy grid as axis-aligned edges, for exact lidar ray casts.

A beam from free space stops where it first enters an occupied cell, and it can only enter one
through a cell side shared with a free cell. Those sides, merged into maximal straight runs, are
few on a building-site map (96 on env2, whose clutter is axis-aligned boxes; 316 on the 20 m
floor plan), so testing a beam against each of them is both exact and cheaper than marching
through the grid.

Each edge is a row ``(pos, lo, hi, side)`` with an axis: axis 0 is the vertical line
``x = pos`` for ``lo <= y <= hi``, axis 1 the horizontal line ``y = pos`` for ``lo <= x <= hi``.
``side`` is +1 when the occupied cell lies on the high side (larger x or y), -1 otherwise: the
edge is seen only by beams that travel toward ``side``.

Edges are listed per square tile of the map (:func:`tile_index`): a tile keeps the edges within
lidar range of any point in it, so a large floor plan costs what its neighbourhood costs. For
the cast the lists are also copied out tile by tile (:attr:`EdgeIndex.tile_edges`), each tile's
vertical edges first: a beam loop then reads a tile's edges from contiguous memory and never
branches on the axis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Above this many candidate edges per tile (on average) the grid march is cheaper.
MAX_EDGES_PER_TILE = 400


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Maximal runs of True along axis 1 of a 2D mask: (line, first, last) index arrays."""
    padded = np.zeros((mask.shape[0], mask.shape[1] + 2), dtype=np.int8)
    padded[:, 1:-1] = mask
    d = np.diff(padded, axis=1)
    line, first = np.nonzero(d == 1)
    _, end = np.nonzero(d == -1)  # row-major order pairs each start with its end
    return line, first, end - 1


def boundary_edges(
    occupied: np.ndarray, resolution: float, origin: tuple[float, float]
) -> tuple[np.ndarray, np.ndarray]:
    """Cell sides between occupied and free cells, merged into runs.

    Args:
        occupied: ``(rows, cols)`` bool grid; row 0 is the bottom (smallest y).
        resolution: cell size in metres.
        origin: world position of the grid's lower-left corner.

    Returns:
        ``edges`` ``(E, 4)`` float64 rows ``(pos, lo, hi, side)`` and ``axis`` ``(E,)`` int64.
    """
    occ = np.asarray(occupied, dtype=bool)
    ox, oy = float(origin[0]), float(origin[1])
    res = float(resolution)
    parts, axes = [], []
    # Vertical sides: between columns c - 1 and c, at x = ox + c * res, running along rows.
    left, right = occ[:, :-1], occ[:, 1:]
    for side, mask in ((1.0, right & ~left), (-1.0, left & ~right)):
        col, r0, r1 = _runs(mask.T)  # runs along rows, one line per column boundary
        parts.append(
            np.c_[ox + (col + 1) * res, oy + r0 * res, oy + (r1 + 1) * res, np.full(len(col), side)]
        )
        axes.append(np.zeros(len(col), dtype=np.int64))
    # Horizontal sides: between rows r - 1 and r, at y = oy + r * res, running along columns.
    below, above = occ[:-1, :], occ[1:, :]
    for side, mask in ((1.0, above & ~below), (-1.0, below & ~above)):
        row, c0, c1 = _runs(mask)
        parts.append(
            np.c_[oy + (row + 1) * res, ox + c0 * res, ox + (c1 + 1) * res, np.full(len(row), side)]
        )
        axes.append(np.ones(len(row), dtype=np.int64))
    edges = np.ascontiguousarray(np.concatenate(parts).reshape(-1, 4), dtype=np.float64)
    return edges, np.concatenate(axes)


@dataclass(frozen=True)
class EdgeIndex:
    """Edges of a map and, per tile, the ones a lidar of range ``range_max`` can reach.

    ``geometry`` is ``(x0, y0, 1 / tile, cols, rows)`` of the tile grid; the edges of tile
    ``(r, c)`` are ``index[start[k]:start[k + 1]]`` with ``k = r * cols + c``, the vertical
    ones (axis 0) before ``split[k]``. ``tile_edges`` is ``edges[index].T``, ``(4, len(index))``:
    per tile entry the edge's ``pos``, ``lo``, ``hi`` and ``side``, contiguous for the cast.
    """

    edges: np.ndarray
    axis: np.ndarray
    start: np.ndarray
    index: np.ndarray
    geometry: np.ndarray
    split: np.ndarray
    tile_edges: np.ndarray

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k != "tile_edges"}  # rebuilt

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)  # a frozen dataclass: its fields are set as __init__ does
        object.__setattr__(self, "tile_edges", np.ascontiguousarray(self.edges[self.index].T))

    @property
    def kernel_args(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """What the compiled cast reads: ``(tile_edges, split, start, geometry)``."""
        return self.tile_edges, self.split, self.start, self.geometry

    @property
    def mean_per_tile(self) -> float:
        tiles = len(self.start) - 1
        return float(self.start[-1]) / max(tiles, 1)

    @staticmethod
    def empty() -> EdgeIndex:
        """No edges: the simulator marches through the grid instead."""
        return EdgeIndex(
            np.zeros((0, 4)),
            np.zeros(0, np.int64),
            np.zeros(2, np.int64),
            np.zeros(0, np.int64),
            np.array([0.0, 0.0, 1.0, 0.0, 0.0]),  # no tile columns: the cast marches
            np.zeros(1, np.int64),
            np.zeros((4, 0)),
        )


def _facing(starts: np.ndarray, tile: float, edges: np.ndarray) -> np.ndarray:
    """``(len(starts), E)``: whether some position of each tile row or column (from ``starts``,
    ``tile`` wide, across the lines ``pos`` of the edges) lies on an edge's free side: at or
    below ``pos`` for ``side`` +1, at or above it for -1.

    The outer tiles also serve positions beyond the extent (the cast clamps to them), and a
    micrometre of slack covers the rounding of a position on a tile boundary, so no tile loses
    an edge the cast would test.
    """
    slack = 1e-6
    outer = np.arange(len(starts))
    lo = np.where(outer == 0, -np.inf, starts - slack)
    hi = np.where(outer == len(starts) - 1, np.inf, starts + tile + slack)
    pos, side = edges[:, 0], edges[:, 3]
    return np.where(side[None, :] > 0, lo[:, None] <= pos, hi[:, None] >= pos)


def tile_index(
    edges: np.ndarray,
    axis: np.ndarray,
    extent: tuple[float, float, float, float],
    range_max: float,
    tile: float = 0.5,
) -> EdgeIndex:
    """Per tile of size ``tile`` over ``extent = (x0, y0, x1, y1)``, the edges within
    ``range_max`` of some point of the tile (the exact distance between two boxes) and facing
    some point of it."""
    x0, y0, x1, y1 = extent
    cols = max(1, int(np.ceil((x1 - x0) / tile)))
    rows = max(1, int(np.ceil((y1 - y0) / tile)))
    vertical = axis == 0
    # Each edge's bounding box (degenerate in one direction).
    ex0 = np.where(vertical, edges[:, 0], edges[:, 1])
    ex1 = np.where(vertical, edges[:, 0], edges[:, 2])
    ey0 = np.where(vertical, edges[:, 1], edges[:, 0])
    ey1 = np.where(vertical, edges[:, 2], edges[:, 0])
    tx0 = x0 + np.arange(cols) * tile
    ty0 = y0 + np.arange(rows) * tile
    gap_x = np.maximum(0.0, np.maximum(ex0[None, :] - (tx0[:, None] + tile), tx0[:, None] - ex1))
    gap_y = np.maximum(0.0, np.maximum(ey0[None, :] - (ty0[:, None] + tile), ty0[:, None] - ey1))
    # An edge is seen only from its free side (the cast skips it from the other): drop it from
    # tiles that lie wholly on its occupied side.
    faces_x = _facing(tx0, tile, edges)  # (cols, E), for the vertical edges
    faces_y = _facing(ty0, tile, edges)  # (rows, E), for the horizontal ones
    # Per tile the vertical edges first, then the horizontal ones, each in edge order: the
    # edges in that order once, then each row of tiles' hits row-major.
    order = np.concatenate([np.flatnonzero(vertical), np.flatnonzero(~vertical)])
    n_vert = int(np.count_nonzero(vertical))
    lists, counts = [], np.zeros(rows * cols, dtype=np.int64)
    n_vertical = np.zeros(rows * cols, dtype=np.int64)
    for r in range(rows):
        near = np.hypot(gap_x, gap_y[r][None, :]) <= range_max  # (cols, E)
        near &= np.where(vertical[None, :], faces_x, faces_y[r][None, :])
        ordered = near[:, order]
        lists.append(order[np.nonzero(ordered)[1]])
        counts[r * cols : (r + 1) * cols] = np.count_nonzero(ordered, axis=1)
        n_vertical[r * cols : (r + 1) * cols] = np.count_nonzero(ordered[:, :n_vert], axis=1)
    start = np.zeros(rows * cols + 1, dtype=np.int64)
    np.cumsum(counts, out=start[1:])
    index = np.concatenate(lists).astype(np.int64) if lists else np.zeros(0, np.int64)
    geometry = np.array([x0, y0, 1.0 / tile, cols, rows], dtype=np.float64)
    split = start[:-1] + n_vertical
    table = np.ascontiguousarray(edges[index].T)
    return EdgeIndex(edges, axis.astype(np.int64), start, index, geometry, split, table)
