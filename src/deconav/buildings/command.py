"""``deconav import-map FILE --out DIR``: an IFC storey or a DXF plan to a deconav scenario."""

from __future__ import annotations

import importlib.util
import re
import time
from pathlib import Path

from deconav.errors import DecoNavError

NEEDS = {".ifc": ("ifcopenshell", "shapely"), ".dxf": ("ezdxf", "shapely")}


def require(suffix: str) -> None:
    """One error line if the optional libraries for this kind of file are not installed."""
    missing = [m for m in NEEDS[suffix] if importlib.util.find_spec(m) is None]
    if missing:
        raise DecoNavError(
            f"import-map of {suffix} files needs {' and '.join(missing)}: "
            "pip install 'deconav[buildings]'"
        )


def import_map(
    file: str | Path,
    out: str | Path,
    *,
    storey: str | None = None,
    cut_height: float = 1.0,
    resolution: float = 0.05,
    margin: float = 0.5,
    layers: str | None = None,
    units: str | None = None,
    wall_thickness: float = 0.15,
    room_layer: str | None = None,
    name: str | None = None,
) -> str:
    """Import ``file`` (``.ifc`` or ``.dxf``) into ``out`` and return the summary line.

    Args:
        file: the building model or drawing.
        out: output directory for ``map.yaml``, ``map.pgm``, ``scenario.yaml`` and
            ``scenario-construction.yaml`` (the plan with clutter and workers, docs/buildings.md).
        storey: IFC only: the storey's name or index (lowest first); default the lowest.
        cut_height: IFC only: the section plane's height above the storey's floor, metres.
        resolution: cell size, metres.
        margin: free border around the plan, metres.
        layers: DXF only: comma-separated layer names holding the obstacles.
        units: DXF only: the drawing unit (m, cm, mm, in, ft); default the file's $INSUNITS.
        wall_thickness: DXF only: width given to open lines and arcs, metres.
        room_layer: DXF only: layer whose closed outlines are rooms, named by the text in them.
        name: the scenario's name (default from the file and storey).
    """
    started = time.perf_counter()
    path = Path(file)
    suffix = path.suffix.lower()
    if suffix not in NEEDS:
        raise DecoNavError(f"{path}: import-map reads .ifc (IFC) and .dxf (DXF) files")
    if not resolution > 0 or not margin >= 0:
        raise DecoNavError(f"{path}: --resolution must be positive and --margin not negative")
    require(suffix)
    from deconav.buildings.plan import write_plan

    if suffix == ".ifc":
        if layers or room_layer or units:
            raise DecoNavError(f"{path}: --layers, --room-layer and --units are for DXF files")
        from deconav.buildings.ifc import read_storey

        plan = read_storey(path, storey, cut_height)
        default = path.stem + (f"-{storey}" if storey is not None else "")
    else:
        if storey is not None:
            raise DecoNavError(f"{path}: --storey is for IFC files")
        from deconav.buildings.dxf import read_dxf

        plan = read_dxf(path, layers, units, wall_thickness, room_layer)
        default = path.stem
    scenario, grid = write_plan(plan, out, resolution, name or _slug(default), margin)
    rows, cols = grid.shape
    return (
        f"{scenario}: {plan.source}: {plan.elements} elements, {len(plan.rooms)} rooms, "
        f"{cols}x{rows} cells at {resolution} m ({time.perf_counter() - started:.1f} s)"
    )


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", text).strip("-") or "imported"
