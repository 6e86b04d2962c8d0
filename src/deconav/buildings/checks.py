"""Checks of an imported building: can the robot get from every room to every other?"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from deconav.sim.geodesic import GeodesicField
from deconav.sim.grid import OccupancyGrid, region_mask


def room_anchor(grid: OccupancyGrid, outline: Sequence[tuple[float, float]]) -> tuple[float, float]:
    """The centre of the cell of a room with the most clearance: where the robot fits best."""
    clear = np.where(region_mask(grid, tuple(outline)), grid.clearance, -1.0)
    r, c = np.unravel_index(int(np.argmax(clear)), clear.shape)
    return field_xy(grid, int(r), int(c))


def room_distances(
    grid: OccupancyGrid, outlines: Sequence[Sequence[tuple[float, float]]], clearance: float
) -> np.ndarray:
    """Geodesic distances (m) between the rooms' anchors for a robot of radius ``clearance``:
    ``D[i, j]`` is the shortest drivable path from room i to room j (``inf`` if none), by
    deconav's fast-marching field on the map (:class:`~deconav.sim.geodesic.GeodesicField`)."""
    field = GeodesicField(grid, clearance)  # on the map's own cells
    cells = [grid.world_to_cell(*room_anchor(grid, o)) for o in outlines]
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
