"""The exact Euclidean feature transform of a 2-D grid, compiled: the floor generator's checks
call it a few thousand times a floor, mostly on small windows, where SciPy's
``ndimage.distance_transform_edt(..., return_indices=True)`` spends most of its time in Python
around the C core.

It is SciPy's algorithm (``_ComputeFT`` / ``_VoronoiFT`` of ``ni_morphology.c``, Maurer et al.
2003: a Voronoi sweep along the rows of each column, then along the columns of each row), line
for line with the same comparisons in the same order, so that where two obstacle cells are
equally near it picks the same one: the indices and the distances are bitwise SciPy's (tested
on random and generated maps), and a floor drawn with it is the floor drawn with SciPy.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _sweep(along, other, present, coor, g, out_along, out_other):
    """One line of ``_VoronoiFT``: ``along[i]`` / ``other[i]`` the feature of element ``i``
    (its coordinate along the line and the other one), ``present[i]`` whether it has one,
    ``coor`` the line's other coordinate; writes the nearest feature of every element (ties:
    the one earlier on the line). All values are small integers, so int64 is exactly SciPy's
    double arithmetic."""
    n = len(along)
    last = -1
    for i in range(n):
        if not present[i]:
            continue
        fd = along[i]
        tw = other[i] - coor
        w_r = tw * tw
        while last >= 1:
            i1 = g[last]
            i2 = g[last - 1]
            f1 = along[i1]
            a = f1 - along[i2]
            b = fd - f1
            tu = other[i2] - coor
            tv = other[i1] - coor
            c = a + b
            if c * (tv * tv) - b * (tu * tu) - a * w_r - a * b * c <= 0:
                break
            last -= 1
        last += 1
        g[last] = i
    if last < 0:
        return False
    top = last
    last = 0
    for i in range(n):
        t = along[g[last]] - i
        u = other[g[last]] - coor
        d1 = t * t + u * u
        while last < top:
            t = along[g[last + 1]] - i
            u = other[g[last + 1]] - coor
            d2 = t * t + u * u
            if d1 <= d2:
                break
            d1 = d2
            last += 1
        out_along[i] = along[g[last]]
        out_other[i] = other[g[last]]
    return True


@njit(cache=True)
def feature_transform(free: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each cell of the boolean grid ``free``, the nearest cell that is not free: its row
    and column (int32, as SciPy's indices; -1 rows where the grid has no such cell) and the
    distance between the centres in cells (float64). Bitwise
    ``ndimage.distance_transform_edt(free, return_indices=True)``."""
    rows, cols = free.shape
    fr = np.full((rows, cols), -1, dtype=np.int32)
    fc = np.zeros((rows, cols), dtype=np.int32)
    # Along each column SciPy's sweep keeps every obstacle cell (all share the column) and
    # gives each cell the nearest, the upper one of two equally near: two scans, row-major.
    up = np.full(cols, -1, dtype=np.int64)  # the last obstacle row seen above, per column
    for r in range(rows):
        for c in range(cols):
            if not free[r, c]:
                up[c] = r
            if up[c] >= 0:
                fr[r, c] = up[c]
                fc[r, c] = c
    down = np.full(cols, -1, dtype=np.int64)
    for r in range(rows - 1, -1, -1):
        for c in range(cols):
            if not free[r, c]:
                down[c] = r
            if down[c] >= 0 and (fr[r, c] < 0 or down[c] - r < r - fr[r, c]):
                fr[r, c] = down[c]
                fc[r, c] = c
    n = cols
    g = np.empty(n, dtype=np.int64)
    along = np.empty(n, dtype=np.int64)
    other = np.empty(n, dtype=np.int64)
    present = np.empty(n, dtype=np.bool_)
    out_a = np.empty(n, dtype=np.int64)
    out_o = np.empty(n, dtype=np.int64)
    for r in range(rows):  # along each row (axis 1): the full Voronoi sweep
        for c in range(cols):
            along[c] = fc[r, c]
            other[c] = fr[r, c]
            present[c] = fr[r, c] >= 0
        if _sweep(along, other, present, r, g, out_a, out_o):
            for c in range(cols):
                fc[r, c] = out_a[c]
                fr[r, c] = out_o[c]
    dist = np.empty((rows, cols), dtype=np.float64)
    for r in range(rows):
        for c in range(cols):
            dr = np.float64(fr[r, c] - r)
            dc = np.float64(fc[r, c] - c)
            dist[r, c] = np.sqrt(dr * dr + dc * dc)
    return dist, fr, fc


def distance_to_obstacles(free: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(dist, (rows, cols))``: :func:`feature_transform` of ``free`` in the shape SciPy
    returns (``ndimage.distance_transform_edt(free, return_indices=True)``)."""
    dist, fr, fc = feature_transform(np.ascontiguousarray(free, dtype=np.bool_))
    return dist, np.stack((fr, fc))
