"""IFC storey to plan: IfcOpenShell computes every element's shape in world coordinates, and the
storey is cut by the horizontal plane ``cut_height`` above its floor.

How each kind of element becomes plan (docs/buildings.md says the same for users):

- walls, columns, slabs, beams, windows, railings, proxies and every other physical element:
  their section at the cut plane is occupied;
- stairs (IfcStair, IfcStairFlight) and furniture (IfcFurnishingElement): their footprint, the
  projection of the part below the cut plane, is occupied (a flight cut at 1 m shows only its
  top treads; a bed or a table lower than the plane would not show at all);
- doors (IfcDoor, leaf and lining) are not obstacles: a door is taken as open, its passage the
  width of the opening it fills (the rough opening, a few cm wider than the clear width);
- an opening (IfcOpeningElement) that reaches the floor is cut out of its wall's section; one
  whose bottom is above the floor (a window's, a hatch's) is not, because the robot can pass
  only openings that reach the floor. The cut is done in plan (shapely), not by IfcOpenShell's
  3D booleans, which are most of the cost of a model's geometry;
- holes in the storey's floor slab (openings through it, or holes in its profile: a stair void,
  a shaft) are occupied: the robot would fall;
- IfcSpace volumes are not obstacles: each becomes a named room.
"""

from __future__ import annotations

import multiprocessing
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import Polygon

from deconav.buildings.plan import Plan, RoomOutline, mesh_footprint, mesh_section, polygons_of
from deconav.errors import DecoNavError

FOOTPRINT_CLASSES = ("IfcStair", "IfcStairFlight", "IfcFurnishingElement")
NOT_OBSTACLES = ("IfcDoor", "IfcFeatureElement", "IfcVirtualElement", "IfcSpatialElement")
FLOOR_STEP = 0.05  # m: an opening whose bottom is higher than this above the floor is closed
GEOMETRY_LIBRARY = "hybrid-cgal-simple-opencascade"
FLOOR_SLAB_TOLERANCE = 0.3  # m: a slab whose top is this close to the floor level is the floor


def open_model(path: Path):
    """The IfcOpenShell model of ``path``, or one error line if it is not an IFC file."""
    import ifcopenshell

    try:
        return ifcopenshell.open(str(path))
    except (ifcopenshell.Error, OSError, RuntimeError, ValueError) as exc:
        raise DecoNavError(f"{path}: not an IFC file ({exc})") from None


def storeys_of(model) -> list[tuple[object, float]]:
    """``(storey, elevation in metres)`` of every IfcBuildingStorey, lowest first."""
    import ifcopenshell.util.placement
    import ifcopenshell.util.unit

    scale = ifcopenshell.util.unit.calculate_unit_scale(model)
    out = []
    for storey in model.by_type("IfcBuildingStorey"):
        if storey.ObjectPlacement is not None:
            z = ifcopenshell.util.placement.get_local_placement(storey.ObjectPlacement)[2, 3]
        else:
            z = storey.Elevation or 0.0
        out.append((storey, float(z) * scale))
    return sorted(out, key=lambda s: s[1])


def pick_storey(path: Path, model, which: str | None) -> tuple[int, object, float, float | None]:
    """The storey named ``which`` (or of index ``which``; the lowest if None): its index,
    entity, elevation and the elevation of the storey above it (None for the top one)."""
    storeys = storeys_of(model)
    if not storeys:
        raise DecoNavError(f"{path}: the model has no IfcBuildingStorey")
    listing = ", ".join(f"{i} {s.Name!r} ({z:.2f} m)" for i, (s, z) in enumerate(storeys))
    index = 0 if which is None else None
    if which is not None:
        names = [s.Name for s, _ in storeys]
        if which in names:
            index = names.index(which)
        elif which.lstrip("-").isdigit() and -len(storeys) <= int(which) < len(storeys):
            index = int(which) % len(storeys)
        else:
            raise DecoNavError(
                f"{path}: --storey {which}: no such storey; the storeys are {listing}"
            )
    storey, z = storeys[index]
    above = next((za for _, za in storeys[index + 1 :] if za > z + 1e-6), None)
    return index, storey, z, above


def _members(model, storey) -> list:
    """The storey's products: its decomposition (contained and aggregated, recursively), the
    elements referenced into it (multi-storey columns, stairs) and the openings in any of them."""
    import ifcopenshell.util.element

    products = set(ifcopenshell.util.element.get_decomposition(storey))
    for rel in getattr(storey, "ReferencesElements", ()) or ():
        products.update(rel.RelatedElements)
    for p in list(products):
        for rel in getattr(p, "HasOpenings", ()) or ():
            products.add(rel.RelatedOpeningElement)
    return [p for p in products if p.Representation is not None and _wanted(p)]


def _wanted(product) -> bool:
    """Whether a product's shape is needed: spaces, openings and every obstacle (not doors)."""
    if product.is_a("IfcSpace") or product.is_a("IfcOpeningElement"):
        return True
    return not any(product.is_a(c) for c in NOT_OBSTACLES)


def _shapes(model, products: list):
    """``(product, verts (n, 3), faces (m, 3))`` for each product, world metres."""
    import ifcopenshell.geom

    settings = ifcopenshell.geom.settings()
    settings.set("use-world-coords", True)
    settings.set("disable-opening-subtractions", True)  # done in plan, see the module doc
    threads = max(1, min(8, multiprocessing.cpu_count()))
    # CGAL's simple kernel meshes extrusions and breps about 3x faster than OpenCASCADE here
    # (0.7 against 2 ms a shape) and hands what it cannot do to OpenCASCADE.
    iterator = ifcopenshell.geom.iterator(
        settings, model, threads, include=products, geometry_library=GEOMETRY_LIBRARY
    )
    if not iterator.initialize():
        return
    while True:
        shape = iterator.get()
        verts = np.asarray(shape.geometry.verts, dtype=np.float64).reshape(-1, 3)
        faces = np.asarray(shape.geometry.faces, dtype=np.int64).reshape(-1, 3)
        if len(faces):
            yield model.by_id(shape.id), verts, faces
        if not iterator.next():
            return


def read_storey(path: str | Path, storey: str | None = None, cut_height: float = 1.0) -> Plan:
    """The plan of one storey of an IFC file, cut ``cut_height`` metres above its floor.

    Args:
        path: the ``.ifc`` file.
        storey: the storey's name or index (lowest first); None for the lowest.
        cut_height: height of the section plane above the storey's elevation, metres.

    Raises:
        DecoNavError: not an IFC file, unknown storey (the message lists them), a cut plane at or
            below the floor or at or above the storey above (or above every element of the top
            storey).
    """
    path = Path(path)
    if not path.is_file():
        raise DecoNavError(f"{path}: file not found")
    model = open_model(path)
    index, entity, floor, above = pick_storey(path, model, storey)
    label = f"{path.name} storey {entity.Name!r}"
    if not cut_height > 0:
        raise DecoNavError(f"{label}: --cut-height {cut_height}: must be above the floor (> 0)")
    if above is not None and floor + cut_height >= above:
        raise DecoNavError(
            f"{label}: --cut-height {cut_height} is above the storey (the next one starts "
            f"{above - floor:.2f} m above its floor)"
        )
    plan = Plan(source=f"{label} (index {index}) cut at {cut_height:.2f} m")
    z_cut = floor + cut_height
    sections: dict[int, list[Polygon]] = {}  # element id -> its section, openings not yet cut
    openings: dict[int, list] = {}  # host element id -> its openings' (verts, faces)
    floor_slabs, top = [], -np.inf
    for product, verts, faces in _shapes(model, _members(model, entity)):
        if product.is_a("IfcSpace"):
            _add_room(plan, product, verts, faces, z_cut)
        elif product.is_a("IfcOpeningElement"):
            for rel in product.VoidsElements or ():
                openings.setdefault(rel.RelatingBuildingElement.id(), []).append((verts, faces))
        else:
            top = max(top, float(verts[:, 2].max()))
            plan.elements += 1
            if any(product.is_a(c) for c in FOOTPRINT_CLASSES):
                plan.add(mesh_footprint(verts, faces, z_cut))
                continue
            sections[product.id()] = polygons_of(mesh_section(verts, faces, z_cut))
            if (
                product.is_a("IfcSlab")
                and abs(float(verts[:, 2].max()) - floor) <= FLOOR_SLAB_TOLERANCE
            ):
                floor_slabs.append((product.id(), verts, faces))
    if above is None and plan.elements and top <= z_cut:
        raise DecoNavError(
            f"{label}: --cut-height {cut_height} is above the storey (its highest element ends "
            f"{top - floor:.2f} m above its floor)"
        )
    for eid, polys in sections.items():
        plan.obstacles.extend(_cut_openings(polys, openings.get(eid, ()), floor))
    for eid, verts, faces in floor_slabs:
        _add_floor_holes(plan, verts, faces, openings.get(eid, ()))
    plan.rooms.sort(key=lambda r: (r.name, r.long_name or ""))  # threads yield in any order
    return plan


def _add_room(plan: Plan, space, verts: np.ndarray, faces: np.ndarray, z_cut: float) -> None:
    """An IfcSpace as a room: its section at the cut plane (mid-height if the plane misses it)."""
    zlo, zhi = float(verts[:, 2].min()), float(verts[:, 2].max())
    z = z_cut if zlo < z_cut < zhi else 0.5 * (zlo + zhi)
    polys = polygons_of(mesh_section(verts, faces, z))
    if not polys:
        return
    outline = max(polys, key=lambda p: p.area)
    name = space.Name or space.LongName or f"space #{space.id()}"
    plan.rooms.append(RoomOutline(str(name), space.LongName or None, Polygon(outline.exterior)))


def _cut_openings(polys: list[Polygon], openings, floor: float) -> list[Polygon]:
    """An element's section less the plan of its openings that reach the floor (doors,
    passages), each cut at its own mid-height so that a door stays open whatever the cut
    height; openings higher up (windows) leave the element closed in plan."""
    cuts = [
        mesh_section(verts, faces, 0.5 * (float(verts[:, 2].min()) + float(verts[:, 2].max())))
        for verts, faces in openings
        if float(verts[:, 2].min()) <= floor + FLOOR_STEP
    ]
    cuts = [c for c in cuts if c is not None and not c.is_empty]
    if not polys or not cuts:
        return polys
    hole = shapely.union_all(cuts)
    return [q for p in polys for q in polygons_of(p.difference(hole))]


def _add_floor_holes(plan: Plan, verts: np.ndarray, faces: np.ndarray, openings) -> None:
    """Holes in a floor slab are obstacles (the robot would fall): holes in its profile and its
    openings, both seen at the slab's mid-depth."""
    mid = 0.5 * (float(verts[:, 2].min()) + float(verts[:, 2].max()))
    slab = polygons_of(mesh_section(verts, faces, mid))
    for poly in slab:
        plan.obstacles.extend(Polygon(ring) for ring in poly.interiors)
    outline = shapely.union_all([Polygon(p.exterior) for p in slab]) if slab else None
    for o_verts, o_faces in openings:
        cut = mesh_section(o_verts, o_faces, mid)
        if cut is not None and outline is not None:
            plan.add(cut.intersection(outline))
