"""A floor plan in world metres (obstacle polygons and named rooms), its raster and its files.

Both importers (:mod:`~deconav.buildings.ifc`, :mod:`~deconav.buildings.dxf`) produce a
:class:`Plan`; :func:`write_plan` rasterises it into the map_server pair and writes the scenario
that :func:`deconav.envs.scenario.load_scenario` reads. Shapely does the geometry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import shapely
import yaml
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

from deconav.errors import DecoNavError
from deconav.sim.grid import OccupancyGrid, close_diagonal_gaps, save_map_server

MAX_CELLS = 25_000_000  # 5000 x 5000: a 250 m square at 5 cm, about 25 MB of PGM


@dataclass
class RoomOutline:
    """A named place: an IfcSpace, or a closed outline on a DXF room layer.

    Args:
        name: the short name (IfcSpace ``Name``, often a number such as ``"0.12"``).
        long_name: the descriptive name (IfcSpace ``LongName``, ``"Kitchen"``) or None.
        outline: the room's plan polygon, world metres.
    """

    name: str
    long_name: str | None
    outline: Polygon


@dataclass
class Plan:
    """What an importer read: obstacle polygons (world metres) and rooms.

    Args:
        obstacles: polygons the robot may not enter.
        rooms: the named places, in file order.
        source: what was read, for the scenario's description (``"house.ifc storey 'Ground'"``).
        elements: how many building elements contributed (for the summary line).
    """

    obstacles: list[Polygon] = field(default_factory=list)
    rooms: list[RoomOutline] = field(default_factory=list)
    source: str = ""
    elements: int = 0

    def add(self, geometry: BaseGeometry | None) -> None:
        """Add the polygons of ``geometry`` (anything shapely; lines and points are ignored)."""
        self.obstacles.extend(polygons_of(geometry))


def polygons_of(geometry: BaseGeometry | None) -> list[Polygon]:
    """The non-empty polygons inside any shapely geometry (collections flattened)."""
    if geometry is None or geometry.is_empty:
        return []
    if isinstance(geometry, Polygon):
        return [geometry] if geometry.area > 0 else []
    if isinstance(geometry, MultiPolygon) or hasattr(geometry, "geoms"):
        return [p for g in geometry.geoms for p in polygons_of(g)]
    return []


# --------------------------------------------------------------------------------------------
# Meshes to plan geometry


def mesh_section(verts: np.ndarray, faces: np.ndarray, z: float) -> BaseGeometry | None:
    """The plan section of a closed triangle mesh by the horizontal plane at height ``z``.

    Every triangle that straddles the plane contributes one segment; the segments of a closed
    mesh form closed rings, which :func:`shapely.build_area` assembles into polygons with holes.
    Vertices exactly on the plane are nudged up by a nanometre, so no triangle touches it.

    Args:
        verts: ``(n, 3)`` vertex coordinates, metres.
        faces: ``(m, 3)`` vertex indices of the triangles.
        z: the plane's height, metres.

    Returns:
        The section (polygon, multipolygon or empty), or None if no triangle crosses the plane.
    """
    d = verts[:, 2] - z
    d = np.where(np.abs(d) < 1e-9, 1e-9, d)
    above = d[faces] > 0
    crossing = above.any(axis=1) & ~above.all(axis=1)
    if not crossing.any():
        return None
    f, up = faces[crossing], above[crossing]
    lone = np.where(up.sum(axis=1) == 1, np.argmax(up, axis=1), np.argmin(up, axis=1))
    k = np.arange(len(f))
    a, b, c = f[k, lone], f[k, (lone + 1) % 3], f[k, (lone + 2) % 3]
    p, q = _cut_edge(verts, d, a, b), _cut_edge(verts, d, a, c)
    rings = shapely.build_area(shapely.multilinestrings(np.stack([p, q], axis=1)))
    return shapely.make_valid(rings) if not rings.is_valid else rings


def _cut_edge(verts: np.ndarray, d: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Where edges ``i``-``j`` cross the plane, in plan. The edge is taken from its lower vertex
    index, so the two triangles sharing it compute the same point bit for bit (rings close)."""
    lo, hi = np.minimum(i, j), np.maximum(i, j)
    t = d[lo] / (d[lo] - d[hi])
    pts = verts[lo, :2] + t[:, None] * (verts[hi, :2] - verts[lo, :2])
    return np.round(pts, 9)


def mesh_footprint(verts: np.ndarray, faces: np.ndarray, z_top: float) -> BaseGeometry | None:
    """The plan projection of the triangles of a mesh that reach below height ``z_top``.

    Stairs and furniture take this instead of a section: a stair flight cut at 1 m shows only
    its upper treads and a table or bed lower than the cut plane shows nothing, but the robot
    can drive under neither.

    Args:
        verts: ``(n, 3)`` vertex coordinates, metres.
        faces: ``(m, 3)`` vertex indices of the triangles.
        z_top: faces whose lowest vertex is at or above this height (m) are left out.
    """
    low = verts[faces][:, :, 2].min(axis=1) < z_top
    tri = verts[faces[low]][:, :, :2]
    if not len(tri):
        return None
    polys = shapely.polygons(np.concatenate([tri, tri[:, :1]], axis=1))
    polys = polys[shapely.area(polys) > 1e-12]  # vertical faces project to nothing
    return shapely.union_all(polys) if len(polys) else None


# --------------------------------------------------------------------------------------------
# Raster and files


def plan_bounds(plan: Plan, margin: float) -> tuple[float, float, float, float]:
    """The box around every obstacle and room, grown by ``margin`` metres."""
    shapes = plan.obstacles + [r.outline for r in plan.rooms]
    if not shapes:
        raise DecoNavError(f"{plan.source}: nothing to draw: no obstacle and no room found")
    b = shapely.total_bounds(shapes)
    return (b[0] - margin, b[1] - margin, b[2] + margin, b[3] + margin)


def rasterise(plan: Plan, resolution: float, margin: float = 0.5) -> OccupancyGrid:
    """The plan's occupancy grid: a cell is occupied when its centre lies inside an obstacle.

    The origin is a multiple of ``resolution``, so faces on that lattice fall on cell edges.
    Obstacles thinner than 1.5 cells (a partition, a glass wall) are first grown to that width, so
    that they stay closed (as :func:`deconav.sim.grid.shape_mask` does for thin shapes).

    Args:
        plan: what an importer read.
        resolution: cell size, metres.
        margin: free border around the plan's obstacles and rooms, metres.

    Raises:
        DecoNavError: the grid would have more than :data:`MAX_CELLS` cells.
    """
    x0, y0, x1, y1 = plan_bounds(plan, margin)
    ox = round(math.floor(x0 / resolution) * resolution, 9)
    oy = round(math.floor(y0 / resolution) * resolution, 9)
    cols, rows = math.ceil((x1 - ox) / resolution), math.ceil((y1 - oy) / resolution)
    if rows * cols > MAX_CELLS:
        raise DecoNavError(
            f"{plan.source}: the plan ({x1 - x0:.0f} m x {y1 - y0:.0f} m) at --resolution "
            f"{resolution} needs {rows * cols:,} cells, more than {MAX_CELLS:,}; use a coarser one"
        )
    occ = np.zeros((rows, cols), dtype=bool)
    for poly in plan.obstacles:
        if 2 * poly.area / max(poly.length, 1e-12) < 1.5 * resolution:  # mean width
            poly = poly.buffer(0.75 * resolution - poly.area / max(poly.length, 1e-12))
        bx0, by0, bx1, by1 = poly.bounds
        c0, c1 = (
            max(0, math.floor((bx0 - ox) / resolution)),
            min(cols, math.ceil((bx1 - ox) / resolution)),
        )
        r0, r1 = (
            max(0, math.floor((by0 - oy) / resolution)),
            min(rows, math.ceil((by1 - oy) / resolution)),
        )
        if c1 <= c0 or r1 <= r0:
            continue
        xs = ox + (np.arange(c0, c1) + 0.5) * resolution
        ys = oy + (np.arange(r0, r1) + 0.5) * resolution
        X, Y = np.meshgrid(xs, ys)
        shapely.prepare(poly)
        occ[r0:r1, c0:c1] |= shapely.contains_xy(poly, X, Y)
    return OccupancyGrid(close_diagonal_gaps(occ), resolution, (ox, oy))


def episode_steps(grid: OccupancyGrid, v_max: float = 0.22, dt: float = 0.2) -> int:
    """An episode step limit for the map: twice its half-perimeter at top speed (a route
    through a building is rarely longer), at least the default 500, a multiple of 100."""
    steps = 2 * (grid.width + grid.height) / (v_max * dt)
    return max(500, int(math.ceil(steps / 100.0)) * 100)


def write_plan(
    plan: Plan, out_dir: str | Path, resolution: float, name: str, margin: float = 0.5
) -> tuple[Path, OccupancyGrid]:
    """Rasterise ``plan`` and write ``out_dir/map.yaml`` + ``map.pgm``, ``scenario.yaml`` and
    ``scenario-construction.yaml`` (:func:`construction_scenario`).

    Args:
        plan: what an importer read.
        out_dir: the output directory (made if missing).
        resolution: cell size, metres.
        name: the scenario's name.
        margin: free border around the plan, metres.

    Returns:
        The scenario file's path and the grid.
    """
    grid = rasterise(plan, resolution, margin)
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
        save_map_server(grid, out / "map.yaml")
    except OSError as exc:
        raise DecoNavError(f"{out}: cannot write the map: {exc.strerror or exc}") from None
    head = {
        "name": name,
        "description": f"{plan.source}, {len(plan.rooms)} rooms, imported by deconav import-map",
        "map": {"map_server": "map.yaml"},
        "episode": {"max_steps": episode_steps(grid)},
    }
    text = yaml.safe_dump(head, sort_keys=False, allow_unicode=True, width=100)
    example = (
        plan.rooms[0].long_name or plan.rooms[0].name if plan.rooms else "[xmin, ymin, xmax, ymax]"
    )
    text += (
        f"  # start_regions: [{example}]   # rooms by name or long name (docs/scenarios.md)\n"
        f"  # goal_regions: [{example}]\n"
    )
    if plan.rooms:
        text += "rooms:\n" + "".join(
            "- "
            + yaml.safe_dump(
                _room_entry(r),
                sort_keys=False,
                allow_unicode=True,
                default_flow_style=True,
                width=10**9,
            )  # fmt: skip
            for r in plan.rooms
        )
    path = out / "scenario.yaml"
    path.write_text(text)
    (out / CONSTRUCTION).write_text(construction_scenario(name, path.name))
    return path, grid


CONSTRUCTION = "scenario-construction.yaml"
"""The second scenario :func:`write_plan` writes: the plan as it looks during construction."""


def construction_scenario(name: str, plan_scenario: str) -> str:
    """The text of a scenario that lays the construction-floor generator's clutter and workers
    (drawn per episode seed, docs/sites.md) over the imported plan ``plan_scenario``, which
    stays the known structure; its rooms and start / goal regions are inherited."""
    head = {
        "name": f"{name}-construction",
        "description": f"{name} during construction: clutter and workers drawn per episode seed",
        "extends": plan_scenario,
        "clutter": {"narrowest_passage": 0.7},
        "crowd": {"workers": [1, 3], "drops": [0, 1]},
    }
    return (
        f"# {plan_scenario} (the known plan, its rooms and regions) with construction clutter\n"
        "# and workers over it, drawn per episode seed; fields in docs/scenarios.md\n"
        + yaml.safe_dump(
            head, sort_keys=False, allow_unicode=True, width=100, default_flow_style=None
        )
    )


def _room_entry(room: RoomOutline) -> dict:
    outline = room.outline.simplify(1e-3)  # drops the collinear points of the mesh section
    if outline.is_empty or not isinstance(outline, Polygon):
        outline = room.outline
    coords = [[round(float(x), 3), round(float(y), 3)] for x, y in outline.exterior.coords[:-1]]
    label = room.outline.representative_point()
    entry = {"name": room.name}
    if room.long_name:
        entry["long_name"] = room.long_name
    entry["outline"] = coords
    entry["label_at"] = [round(label.x, 3), round(label.y, 3)]
    return entry
