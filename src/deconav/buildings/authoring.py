"""Write small IFC building models with the IfcOpenShell API: storeys, walls, doors, windows,
columns, slabs with openings, stairs, furniture and spaces, all in metres.

The tests build their fixtures with these (the expected plan is computed from the same numbers
independently), the sample building (:mod:`deconav.buildings.sample`) and the import timing's
synthetic storey use them too. Every element is placed in world coordinates: ``start``/``end``
and ``center`` are plan points, heights are measured from the storey's elevation.

>>> model = new_model([("Ground floor", 0.0)])
>>> storey = model.by_type("IfcBuildingStorey")[0]
>>> wall = add_wall(model, storey, (0, 0), (5, 0), thickness=0.2, height=2.8)
>>> add_door(model, wall, along=2.0, width=0.9, height=2.1)
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import ifcopenshell
import ifcopenshell.api
import numpy as np

Point = tuple[float, float]


def new_model(storeys: Sequence[tuple[str, float]], length_unit: str = "m") -> ifcopenshell.file:
    """An IFC4 project > site > building with ``storeys`` (name, elevation in metres).

    Args:
        storeys: ``(name, elevation)`` of each storey, elevation in metres.
        length_unit: ``"m"`` or ``"mm"``: the project's length unit (the API takes metres
            either way; ``mm`` checks the importer's unit handling).
    """
    model = ifcopenshell.api.run("project.create_file", version="IFC4")
    project = ifcopenshell.api.run("root.create_entity", model, ifc_class="IfcProject", name="P")
    prefix = {"m": None, "mm": "MILLI"}[length_unit]
    length = model.createIfcSIUnit(None, "LENGTHUNIT", prefix, "METRE")
    ifcopenshell.api.run("unit.assign_unit", model, units=[length])
    model3d = ifcopenshell.api.run("context.add_context", model, context_type="Model")
    ifcopenshell.api.run(
        "context.add_context", model, context_type="Model", context_identifier="Body",
        target_view="MODEL_VIEW", parent=model3d,
    )  # fmt: skip
    site = ifcopenshell.api.run("root.create_entity", model, ifc_class="IfcSite", name="Site")
    building = ifcopenshell.api.run(
        "root.create_entity", model, ifc_class="IfcBuilding", name="Building"
    )
    ifcopenshell.api.run("aggregate.assign_object", model, products=[site], relating_object=project)
    ifcopenshell.api.run(
        "aggregate.assign_object", model, products=[building], relating_object=site
    )
    for name, elevation in storeys:
        storey = ifcopenshell.api.run(
            "root.create_entity", model, ifc_class="IfcBuildingStorey", name=name
        )
        storey.Elevation = elevation / _scale(model)
        _place(model, storey, (0.0, 0.0), elevation)
        ifcopenshell.api.run(
            "aggregate.assign_object", model, products=[storey], relating_object=building
        )
    return model


def _scale(model: ifcopenshell.file) -> float:
    import ifcopenshell.util.unit

    return ifcopenshell.util.unit.calculate_unit_scale(model)


def _body(model: ifcopenshell.file):
    import ifcopenshell.util.representation

    return ifcopenshell.util.representation.get_context(model, "Model", "Body", "MODEL_VIEW")


def _elevation(storey) -> float:
    import ifcopenshell.util.placement

    matrix = ifcopenshell.util.placement.get_local_placement(storey.ObjectPlacement)
    return float(matrix[2, 3]) * _scale(storey.file)


def _place(model, product, origin: Point, z: float, angle: float = 0.0, relative_to=None) -> None:
    """Place ``product`` at plan point ``origin``, height ``z`` (m), turned ``angle`` rad."""
    c, s = math.cos(angle), math.sin(angle)
    matrix = np.array(
        [[c, -s, 0, origin[0]], [s, c, 0, origin[1]], [0, 0, 1, z], [0, 0, 0, 1]], dtype=float
    )
    ifcopenshell.api.run("geometry.edit_object_placement", model, product=product, matrix=matrix)


def _element(model, storey, ifc_class: str, name: str | None, representation, origin, z, angle=0.0):
    element = ifcopenshell.api.run("root.create_entity", model, ifc_class=ifc_class, name=name)
    _place(model, element, origin, z, angle)
    ifcopenshell.api.run(
        "geometry.assign_representation", model, product=element, representation=representation
    )
    if storey is not None:
        ifcopenshell.api.run(
            "spatial.assign_container", model, products=[element], relating_structure=storey
        )
    return element


def add_wall(model, storey, start: Point, end: Point, thickness: float, height: float, name=None):
    """A straight wall centred on the segment ``start``-``end`` (m), from the storey's floor up."""
    length = math.dist(start, end)
    angle = math.atan2(end[1] - start[1], end[0] - start[0])
    rep = ifcopenshell.api.run(
        "geometry.add_wall_representation", model, context=_body(model), length=length,
        height=height, thickness=thickness, offset=-0.5 * thickness,
    )  # fmt: skip
    return _element(model, storey, "IfcWall", name, rep, start, _elevation(storey), angle)


def _wall_frame(wall) -> tuple[np.ndarray, float, float]:
    """A wall's placement matrix (SI), its thickness and its container storey's elevation."""
    import ifcopenshell.util.placement

    matrix = ifcopenshell.util.placement.get_local_placement(wall.ObjectPlacement).copy()
    matrix[:3, 3] *= _scale(wall.file)
    solid = wall.Representation.Representations[0].Items[0]
    profile = solid.SweptArea.OuterCurve.Points.CoordList
    ys = [p[1] for p in profile]
    return matrix, (max(ys) - min(ys)) * _scale(wall.file), float(matrix[2, 3])


def _opening(model, wall, along: float, width: float, bottom: float, height: float):
    """An IfcOpeningElement through ``wall`` from ``along`` to ``along + width`` m of its axis."""
    matrix, thickness, z0 = _wall_frame(wall)
    depth = thickness + 0.2  # through the wall with a margin on both faces
    rep = ifcopenshell.api.run(
        "geometry.add_wall_representation", model, context=_body(model), length=width,
        height=height, thickness=depth, offset=-0.5 * depth,
    )  # fmt: skip
    angle = math.atan2(matrix[1, 0], matrix[0, 0])
    origin = (matrix[0, 3] + along * matrix[0, 0], matrix[1, 3] + along * matrix[1, 0])
    opening = _element(model, None, "IfcOpeningElement", None, rep, origin, z0 + bottom, angle)
    ifcopenshell.api.run("feature.add_feature", model, feature=opening, element=wall)
    return opening, origin, angle, z0 + bottom


def add_door(model, wall, along: float, width: float, height: float = 2.1, name=None):
    """A door ``width`` m wide in ``wall``, its opening starting ``along`` m from the wall's start.

    The door (lining and a closed leaf, as a BIM tool writes it) fills an opening cut from the
    floor to ``height``; the importer takes doors as open. (The door and window representations
    take project units, the wall and slab ones metres.)
    """
    return _filled_opening(model, wall, "IfcDoor", along, width, 0.0, height, name)


def add_window(model, wall, along: float, width: float, sill: float, height: float, name=None):
    """A window ``width`` m wide in ``wall`` with its sill ``sill`` m above the floor."""
    return _filled_opening(model, wall, "IfcWindow", along, width, sill, height, name)


def _filled_opening(model, wall, ifc_class: str, along, width, bottom, height, name):
    """An opening cut in ``wall`` and filled by a door or window (``ifc_class``) of its size."""
    opening, origin, angle, z = _opening(model, wall, along, width, bottom, height)
    kind = "door" if ifc_class == "IfcDoor" else "window"
    rep = ifcopenshell.api.run(
        f"geometry.add_{kind}_representation", model, context=_body(model),
        overall_height=height / _scale(model), overall_width=width / _scale(model),
    )  # fmt: skip
    container = wall.ContainedInStructure[0].RelatingStructure
    filling = _element(model, container, ifc_class, name, rep, origin, z, angle)
    ifcopenshell.api.run("feature.add_filling", model, opening=opening, element=filling)
    return filling


def _prism(model, polygon: Sequence[Point], depth: float):
    """A body extruded ``depth`` m up from a plan polygon given relative to the placement."""
    return ifcopenshell.api.run(
        "geometry.add_slab_representation", model, context=_body(model), depth=depth,
        polyline=[tuple(map(float, p)) for p in polygon],
    )  # fmt: skip


def add_column(model, storey, center: Point, size: float, height: float, round_=False, name=None):
    """A square column of side ``size`` m (or a round one of diameter ``size``) at ``center``."""
    if round_:
        n = 48
        angles = [2 * math.pi * k / n for k in range(n)]
        pts = [(0.5 * size * math.cos(a), 0.5 * size * math.sin(a)) for a in angles]
    else:
        h = 0.5 * size
        pts = [(-h, -h), (h, -h), (h, h), (-h, h)]
    rep = _prism(model, pts, height)
    return _element(model, storey, "IfcColumn", name, rep, center, _elevation(storey))


def add_box(model, storey, ifc_class: str, corner: Point, size: Point, bottom: float, top: float,
            name=None):  # fmt: skip
    """An axis-aligned box element (furniture, a proxy) from ``bottom`` to ``top`` m above the
    storey's floor, ``corner`` its lower-left plan corner and ``size`` its plan extent."""
    w, d = size
    rep = _prism(model, [(0, 0), (w, 0), (w, d), (0, d)], top - bottom)
    return _element(model, storey, ifc_class, name, rep, corner, _elevation(storey) + bottom)


def add_space(model, storey, polygon: Sequence[Point], height: float, name: str, long_name=None):
    """An IfcSpace over the plan ``polygon`` (world metres), aggregated into ``storey``."""
    space = ifcopenshell.api.run("root.create_entity", model, ifc_class="IfcSpace", name=name)
    space.LongName = long_name
    _place(model, space, (0.0, 0.0), _elevation(storey))
    ifcopenshell.api.run(
        "geometry.assign_representation", model, product=space,
        representation=_prism(model, polygon, height),
    )  # fmt: skip
    ifcopenshell.api.run("aggregate.assign_object", model, products=[space], relating_object=storey)
    return space


def add_slab(model, storey, polygon: Sequence[Point], depth: float, holes=(), name=None):
    """A floor slab under ``polygon`` (world metres), its top at the storey's floor, with an
    IfcOpeningElement through it for each plan rectangle ``(xmin, ymin, xmax, ymax)`` in
    ``holes`` (a stair void, a shaft)."""
    z0 = _elevation(storey)
    slab = _element(
        model, storey, "IfcSlab", name, _prism(model, polygon, depth), (0, 0), z0 - depth
    )
    for x0, y0, x1, y1 in holes:
        rep = _prism(model, [(0, 0), (x1 - x0, 0), (x1 - x0, y1 - y0), (0, y1 - y0)], depth + 0.2)
        opening = _element(model, None, "IfcOpeningElement", None, rep, (x0, y0), z0 - depth - 0.1)
        ifcopenshell.api.run("feature.add_feature", model, feature=opening, element=slab)
    return slab


def add_stair(model, storey, corner: Point, width: float, going: float, rise: float, steps: int,
              name=None):  # fmt: skip
    """A straight stair flight rising in +x from ``corner``: ``steps`` treads of ``going`` m,
    each ``rise`` m higher, ``width`` m wide (an IfcStair aggregating one IfcStairFlight)."""
    z0 = _elevation(storey)
    # Side profile (x, z) of the flight, extruded across its width: a staircase polygon.
    profile = [(0.0, 0.0), (steps * going, 0.0)]
    for k in range(steps, 0, -1):
        profile += [(k * going, k * rise), ((k - 1) * going, k * rise)]
    verts, faces = _extrude_xz(profile, width)
    rep = ifcopenshell.api.run(
        "geometry.add_mesh_representation", model, context=_body(model), vertices=[verts],
        faces=[faces],
    )  # fmt: skip
    flight = _element(model, None, "IfcStairFlight", name, rep, corner, z0)
    stair = ifcopenshell.api.run("root.create_entity", model, ifc_class="IfcStair", name=name)
    _place(model, stair, corner, z0)
    ifcopenshell.api.run(
        "spatial.assign_container", model, products=[stair], relating_structure=storey
    )
    ifcopenshell.api.run("aggregate.assign_object", model, products=[flight], relating_object=stair)
    return stair


def _extrude_xz(profile: list[Point], width: float) -> tuple[list, list]:
    """A closed mesh: the (x, z) polygon ``profile`` swept from y = 0 to y = ``width``."""
    n = len(profile)
    verts = [(x, 0.0, z) for x, z in profile] + [(x, width, z) for x, z in profile]
    faces = [list(range(n))[::-1], list(range(n, 2 * n))]
    faces += [[k, (k + 1) % n, n + (k + 1) % n, n + k] for k in range(n)]
    return verts, faces
