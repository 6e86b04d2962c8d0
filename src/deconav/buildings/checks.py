"""Checks of an imported building: can the robot get from every room to every other?"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from deconav.sim.geodesic import GeodesicField
from deconav.sim.grid import OccupancyGrid, region_mask


def room_anchor(
    grid: OccupancyGrid, outline: Sequence[tuple[float, float]], within: np.ndarray | None = None
) -> tuple[float, float]:
    """The centre of the cell of a room with the most clearance: where the robot fits best
    (among the cells ``within``, if given)."""
    cells = region_mask(grid, tuple(outline))
    clear = np.where(cells if within is None else cells & within, grid.clearance, -1.0)
    r, c = np.unravel_index(int(np.argmax(clear)), clear.shape)
    return field_xy(grid, int(r), int(c))


def room_distances(
    grid: OccupancyGrid,
    outlines: Sequence[Sequence[tuple[float, float]]],
    clearance: float,
    within: np.ndarray | None = None,
) -> np.ndarray:
    """Geodesic distances (m) between the rooms' anchors for a robot of radius ``clearance``:
    ``D[i, j]`` is the shortest drivable path from room i to room j (``inf`` if none), by
    deconav's fast-marching field on the map (:class:`~deconav.sim.geodesic.GeodesicField`).
    ``within``: cells the anchors are chosen among (default all; e.g. the part of a room the
    plan without clutter lets the robot reach, to check that clutter cut none of it off)."""
    field = GeodesicField(grid, clearance)  # on the map's own cells
    cells = [grid.world_to_cell(*room_anchor(grid, o, within)) for o in outlines]
    rows = np.array([r for r, _ in cells])
    cols = np.array([c for _, c in cells])
    out = np.full((len(cells), len(cells)), np.inf)
    for i, (r, c) in enumerate(cells):
        if not field.blocked[r, c]:  # else the robot does not fit in room i: it reaches nothing
            out[i] = field.compute(*field_xy(grid, r, c))[rows, cols]
    return out


def field_xy(grid: OccupancyGrid, r: int, c: int) -> tuple[float, float]:
    """World centre of cell ``(r, c)``."""
    return grid.origin[0] + (c + 0.5) * grid.resolution, grid.origin[1] + (
        r + 0.5
    ) * grid.resolution
