"""DXF plan to plan: the entities on the chosen layers, read with ezdxf, become obstacles.

- closed shapes (closed polylines, circles, closed splines and ellipses) and filled ones
  (hatches, solids) are solid: a column, a wall drawn as an outline, a shaft;
- open ones (lines, arcs, open polylines and splines) are wall centre lines, widened to
  ``wall_thickness`` with flat ends (the openings between wall pieces keep their drawn width);
- block inserts are expanded, nested ones too; what a block draws on layer ``0`` takes the
  insert's layer, as CAD programs show it;
- on the room layer, each closed outline is a room, named by the TEXT/MTEXT inside it.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import shapely
from shapely.geometry import LineString, Polygon

from deconav.buildings.plan import Plan, RoomOutline, polygons_of
from deconav.errors import DecoNavError

UNITS = {"m": 6, "cm": 5, "mm": 4, "in": 1, "ft": 2}  # $INSUNITS codes
CHORD = 0.005  # m: curves are flattened to within 5 mm
SOLID_TYPES = {"HATCH", "MPOLYGON", "SOLID", "TRACE", "CIRCLE"}
CURVE_TYPES = {"LINE", "ARC", "LWPOLYLINE", "POLYLINE", "SPLINE", "ELLIPSE"} | SOLID_TYPES


def _open(path: Path):
    import ezdxf

    if not path.is_file():
        raise DecoNavError(f"{path}: file not found")
    try:
        return ezdxf.readfile(str(path))
    except (OSError, ezdxf.DXFError, UnicodeDecodeError, ValueError) as exc:
        raise DecoNavError(f"{path}: not a DXF file ({exc})") from None


def _scale(path: Path, doc, units: str | None) -> tuple[float, str]:
    """Metres per drawing unit, and how the unit was decided (for the summary)."""
    import ezdxf.units

    if units is not None:
        if units not in UNITS:
            raise DecoNavError(f"{path}: --units {units}: use one of {', '.join(UNITS)}")
        code, how = UNITS[units], f"units {units}"
    else:
        code = int(doc.header.get("$INSUNITS", 0))
        name = next((k for k, v in UNITS.items() if v == code), None)
        if name is None:
            code, how = 6, "units m (assumed; the file names none, give --units)"
        else:
            how = f"units {name} ($INSUNITS)"
    return ezdxf.units.conversion_factor(code, 6), how


def _entities(layout, layer: str | None = None) -> Iterator:
    """Every graphic entity of ``layout`` with block inserts expanded (recursively), each
    entity's effective layer in ``dxf.layer`` (layer 0 inside a block takes the insert's)."""
    for entity in layout:
        if entity.dxftype() == "INSERT":
            here = entity.dxf.layer if layer is None or entity.dxf.layer != "0" else layer
            yield from _entities(entity.virtual_entities(), here)
            continue
        if layer is not None and entity.dxf.layer == "0":
            entity.dxf.layer = layer
        yield entity


def _rings(entity, chord: float) -> list[list[tuple[float, float]]]:
    """The entity's outline(s) as lists of plan points (drawing units)."""
    import ezdxf.path

    if entity.dxftype() in ("HATCH", "MPOLYGON"):
        paths = ezdxf.path.from_hatch(entity)
    else:
        paths = [ezdxf.path.make_path(entity)]
    return [[(v.x, v.y) for v in p.flattening(chord)] for p in paths if len(p) or p.has_sub_paths]


def _is_closed(entity, pts: list) -> bool:
    kind = entity.dxftype()
    if kind in SOLID_TYPES:
        return True
    if kind in ("LWPOLYLINE", "POLYLINE"):
        return bool(entity.is_closed)
    if kind == "SPLINE":
        return bool(entity.closed)
    return len(pts) > 3 and pts[0] == pts[-1] and kind != "ARC"


def _geometry(entity, scale: float, half_width: float):
    """An entity's obstacle polygon(s) in metres, or None."""
    chord = CHORD / scale
    rings = [[(x * scale, y * scale) for x, y in r] for r in _rings(entity, chord)]
    rings = [r for r in rings if len(r) >= 2]
    if not rings:
        return None
    if _is_closed(entity, rings[0]):
        closed = [r for r in rings if len(r) >= 3]
        if not closed:
            return None
        return shapely.build_area(
            shapely.GeometryCollection([LineString(r + r[:1]) for r in closed])
        )
    lines = shapely.MultiLineString(rings)
    return lines.buffer(half_width, cap_style="flat", join_style="mitre")


def read_dxf(
    path: str | Path,
    layers: str | None,
    units: str | None = None,
    wall_thickness: float = 0.15,
    room_layer: str | None = None,
) -> Plan:
    """The plan drawn on ``layers`` (comma-separated) of a DXF file's model space.

    Args:
        path: the ``.dxf`` file.
        layers: the obstacle layers, comma-separated (case-insensitive, as in CAD).
        units: the drawing unit (m, cm, mm, in, ft); None for the file's ``$INSUNITS``.
        wall_thickness: the width of walls drawn as open lines, metres.
        room_layer: a layer of closed room outlines with their names as text inside, or None.

    Raises:
        DecoNavError: not a DXF file, no ``--layers``, a layer the drawing does not have (the
            message lists its layers), a non-positive wall thickness.
    """
    path = Path(path)
    doc = _open(path)
    if not wall_thickness > 0:
        raise DecoNavError(f"{path}: --wall-thickness {wall_thickness}: must be positive")
    msp = doc.modelspace()
    entities = list(_entities(msp))
    present = {layer.dxf.name.lower(): layer.dxf.name for layer in doc.layers}
    present.update({e.dxf.layer.lower(): e.dxf.layer for e in entities})
    listing = ", ".join(sorted(present.values(), key=str.lower))
    wanted = [w.strip() for w in (layers or "").split(",") if w.strip()]
    if not wanted:
        raise DecoNavError(f"{path}: give --layers (comma-separated); the drawing has {listing}")
    missing = [w for w in wanted + ([room_layer] if room_layer else []) if w.lower() not in present]
    if missing:
        raise DecoNavError(
            f"{path}: no layer {', '.join(missing)} in the drawing; its layers are {listing}"
        )
    scale, how = _scale(path, doc, units)
    plan = Plan(source=f"{path.name} layers {','.join(wanted)}, {how}")
    keep = {w.lower() for w in wanted}
    for entity in entities:
        if entity.dxf.layer.lower() in keep and entity.dxftype() in CURVE_TYPES:
            before = len(plan.obstacles)
            plan.add(_geometry(entity, scale, 0.5 * wall_thickness))
            plan.elements += len(plan.obstacles) > before
    if room_layer:
        plan.rooms = _rooms(entities, room_layer.lower(), scale)
    return plan


def _rooms(entities: list, layer: str, scale: float) -> list[RoomOutline]:
    """Closed outlines on ``layer``, each named by the first text on that layer inside it."""
    on_layer = [e for e in entities if e.dxf.layer.lower() == layer]
    texts = []
    for e in on_layer:
        if e.dxftype() in ("TEXT", "MTEXT"):
            label = e.plain_text() if e.dxftype() == "MTEXT" else e.dxf.text
            p = e.dxf.insert
            texts.append((shapely.Point(p.x * scale, p.y * scale), label.strip()))
    rooms = []
    for e in on_layer:
        if e.dxftype() not in CURVE_TYPES:
            continue
        for poly in polygons_of(_geometry(e, scale, 0.0) if _is_closed(e, [0]) else None):
            name = next((t for pt, t in texts if poly.contains(pt) and t), None)
            rooms.append(
                RoomOutline(name or f"room {len(rooms) + 1}", None, Polygon(poly.exterior))
            )
    return rooms
