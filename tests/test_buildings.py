"""deconav import-map: IFC storeys and DXF plans rasterise to their known geometry.

The fixtures are built here with ``ifcopenshell.api`` and ezdxf; the expected plan is the
analytic footprint of the same numbers (shapely on the dimensions, not on the model).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("ifcopenshell")
pytest.importorskip("ezdxf")
import ezdxf  # noqa: E402
import shapely  # noqa: E402
from scipy import ndimage  # noqa: E402
from shapely.geometry import LineString, Point, Polygon, box  # noqa: E402

from deconav.buildings import authoring as A  # noqa: E402
from deconav.buildings.command import import_map  # noqa: E402
from deconav.cli import main  # noqa: E402
from deconav.envs.scenario import load_scenario  # noqa: E402
from deconav.errors import DecoNavError  # noqa: E402
from deconav.sim.batch import BatchSim  # noqa: E402
from deconav.sim.grid import load_map_server, region_mask  # noqa: E402

RES = 0.05
ROBOT = 0.2  # the default collision radius
DOOR = (3.0, 1.0, 0.9)  # interior wall at x = 3: door from y = 1.0, 0.9 m wide


def _wall(a, b, t):
    return LineString([a, b]).buffer(0.5 * t, cap_style="flat")


def _truth_ifc():
    """The analytic plan of :func:`_build_ifc` at a 1 m cut: what should be occupied."""
    outer = [((0, 0), (6, 0)), ((6, 0), (6, 4)), ((6, 4), (0, 4)), ((0, 4), (0, 0))]
    shapes = [_wall(a, b, 0.2) for a, b in outer]  # the window in the south wall is closed
    x, y0, w = DOOR
    shapes += [_wall((x, 0), (x, y0), 0.1), _wall((x, y0 + w), (x, 4), 0.1)]
    shapes += [_wall((4.0, 1.0), (5.2, 2.5), 0.15)]  # a wall at 51 degrees
    shapes += [box(2.05, 1.65, 2.35, 1.95), Point(4.5, 3.2).buffer(0.15, quad_segs=64)]
    shapes += [box(0.4, 1.2, 1.2, 1.8)]  # a low cabinet: its footprint
    shapes += [box(0.2, 2.8, 2.2, 3.7)]  # the stair flight: its footprint
    shapes += [box(1.5, 0.4, 2.0, 0.9)]  # a hole in the floor slab
    return shapely.union_all(shapes)


def _build_ifc(path, length_unit="m"):
    m = A.new_model([("Ground", 0.0), ("First", 3.0)], length_unit=length_unit)
    ground = m.by_type("IfcBuildingStorey")[0]
    corners = [(0, 0), (6, 0), (6, 4), (0, 4)]
    walls = [A.add_wall(m, ground, corners[i], corners[(i + 1) % 4], 0.2, 2.8) for i in range(4)]
    A.add_window(m, walls[0], along=0.3, width=1.0, sill=0.9, height=1.2)
    x, y0, w = DOOR
    inner = A.add_wall(m, ground, (x, 0), (x, 4), 0.1, 2.8, name="inner")
    A.add_door(m, inner, along=y0, width=w, height=2.1)
    A.add_wall(m, ground, (4.0, 1.0), (5.2, 2.5), 0.15, 2.8, name="slanted")
    A.add_column(m, ground, (2.2, 1.8), 0.3, 2.8)
    A.add_column(m, ground, (4.5, 3.2), 0.3, 2.8, round_=True)
    A.add_box(m, ground, "IfcFurniture", (0.4, 1.2), (0.8, 0.6), 0.0, 0.45, name="cabinet")
    A.add_stair(m, ground, (0.2, 2.8), width=0.9, going=0.25, rise=0.18, steps=8)
    A.add_slab(m, ground, [(-0.1, -0.1), (6.1, -0.1), (6.1, 4.1), (-0.1, 4.1)], 0.2,
               holes=[(1.5, 0.4, 2.0, 0.9)])  # fmt: skip
    A.add_space(
        m, ground, [(0.1, 0.1), (2.95, 0.1), (2.95, 3.9), (0.1, 3.9)], 2.8, "0.01", "Kitchen"
    )
    A.add_space(
        m, ground, [(3.05, 0.1), (5.9, 0.1), (5.9, 3.9), (3.05, 3.9)], 2.8, "0.02", "Living"
    )
    m.write(str(path))
    return path


def _centres(grid):
    X, Y = grid.cell_centers()
    return X, Y


def _compare(grid, truth):
    """IoU of the grid against the truth sampled at cell centres, and the worst misplacement:
    how far (m) an occupied cell's centre is from the truth, and a free one's inside it."""
    X, Y = _centres(grid)
    expected = shapely.contains_xy(truth, X, Y)
    occ = grid.occupied
    iou = (occ & expected).sum() / (occ | expected).sum()
    extra = shapely.distance(truth, shapely.points(X[occ & ~expected], Y[occ & ~expected]))
    inner = truth.buffer(-RES)  # cells deeper than one cell inside must all be occupied
    missed = shapely.contains_xy(inner, X[~occ], Y[~occ]).sum()
    return iou, float(extra.max(initial=0.0)), int(missed)


@pytest.fixture(scope="module")
def ifc_out(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ifc")
    src = _build_ifc(tmp / "flat.ifc")
    line = import_map(src, tmp / "out", resolution=RES)
    return tmp, line


def test_ifc_plan_matches_the_analytic_footprint(ifc_out):
    tmp, line = ifc_out
    assert "storey 'Ground'" in line and "2 rooms" in line
    grid = load_map_server(tmp / "out" / "map.yaml")
    iou, extra, missed = _compare(grid, _truth_ifc())
    assert iou >= 0.95, iou
    assert extra <= math.sqrt(2) * RES  # no occupied cell further than a cell from the truth
    assert missed == 0


def test_ifc_door_is_open_for_the_robot_and_rooms_connect(ifc_out):
    tmp, _ = ifc_out
    grid = load_map_server(tmp / "out" / "map.yaml")
    x, y0, w = DOOR
    # Every cell across the wall inside the gap (one cell in from the jambs) is free.
    ys = np.arange(y0 + RES, y0 + w - RES, RES / 2)
    for xx in np.arange(x - 0.1, x + 0.1 + 1e-9, RES / 2):
        r, c = grid.world_to_cell(np.full_like(ys, xx), ys)
        assert not grid.occupied[r, c].any()
    # The inflated robot passes: the two rooms are one drivable component, through the door only.
    drivable = grid.clearance >= ROBOT
    labels, _ = ndimage.label(drivable)
    at = [grid.world_to_cell(2.5, 2.4), grid.world_to_cell(5.0, 0.6)]  # kitchen, living room
    assert labels[at[0]] == labels[at[1]] != 0
    r, c = grid.world_to_cell(x, y0 + 0.5 * w)
    assert drivable[r, c]
    wall = grid.world_to_cell(x, 3.0)  # the wall itself is closed
    assert grid.occupied[wall]


def test_ifc_plan_does_not_depend_on_the_cut_height(ifc_out, tmp_path):
    """Cut at 2.5 m, above the door (2.1 m) and the window: the door stays open, the wall
    under the window closed, the stair and the cabinet keep their footprints: the plan at 1 m,
    less the window's lining (2.5 cm proud of the wall), which the higher plane misses."""
    import_map(ifc_out[0] / "flat.ifc", tmp_path / "high", cut_height=2.5, resolution=RES)
    high = load_map_server(tmp_path / "high" / "map.yaml")
    low = load_map_server(ifc_out[0] / "out" / "map.yaml")
    assert high.origin == low.origin and high.shape == low.shape
    X, Y = _centres(low)
    differ = high.occupied != low.occupied
    assert shapely.contains_xy(box(0.3, 0.1, 1.3, 0.15), X[differ], Y[differ]).all()
    assert differ.sum() <= 1.0 / RES


def test_ifc_spaces_are_rooms_not_obstacles(ifc_out):
    tmp, _ = ifc_out
    sc = load_scenario(tmp / "out" / "scenario.yaml")
    assert {(r.name, r.long_name) for r in sc.rooms} == {("0.01", "Kitchen"), ("0.02", "Living")}
    kitchen = next(r for r in sc.rooms if r.long_name == "Kitchen")
    assert Polygon(kitchen.outline).equals_exact(box(0.1, 0.1, 2.95, 3.9), 1e-3) or math.isclose(
        Polygon(kitchen.outline).symmetric_difference(box(0.1, 0.1, 2.95, 3.9)).area,
        0,
        abs_tol=1e-4,
    )
    grid = sc.world.grid
    for name, (x, y) in {"Living": (5.0, 0.6), "Kitchen": (2.5, 2.6)}.items():
        assert not grid.occupied[grid.world_to_cell(x, y)], name  # inside a space, no element


def test_room_names_as_start_and_goal_regions(ifc_out, tmp_path):
    tmp, _ = ifc_out
    text = (tmp / "out" / "scenario.yaml").read_text()
    text = text.replace("  # start_regions: [Kitchen]", "  start_regions: [Kitchen]")
    text = text.replace("  # goal_regions: [Kitchen]", "  goal_regions: ['0.02']")
    (tmp / "out" / "rooms.yaml").write_text(text)
    sc = load_scenario(tmp / "out" / "rooms.yaml")
    sim = BatchSim(sc.world, 8, seed=0)
    assert len(sim.start_cands) and len(sim.goal_cands)
    assert shapely.contains_xy(box(0.1, 0.1, 2.95, 3.9), *sim.start_cands.T).all()
    assert shapely.contains_xy(box(3.05, 0.1, 5.9, 3.9), *sim.goal_cands.T).all()
    (tmp / "out" / "bad.yaml").write_text(text.replace("['0.02']", "[Attic]"))
    with pytest.raises(DecoNavError, match=r"goal_regions\[0\].*no room named 'Attic'.*Kitchen"):
        load_scenario(tmp / "out" / "bad.yaml")


def test_construction_scenario_lays_clutter_and_workers_over_the_plan(ifc_out):
    """scenario-construction.yaml: the imported plan is the known structure; clutter and
    workers are drawn per episode seed, only on the plan's free cells inside the rooms, never
    cutting a room off; rooms still work as start and goal regions."""
    from deconav.buildings.checks import room_distances
    from deconav.envs import sites

    out = ifc_out[0] / "out"
    sc = load_scenario(out / "scenario-construction.yaml")
    imported = load_map_server(out / "map.yaml")
    assert sc.site is not None and sc.site.clutter is not None and sc.site.crowd is not None
    assert [r.long_name for r in sc.rooms] == ["Kitchen", "Living"]
    inside = np.logical_or.reduce([region_mask(imported, tuple(r.outline)) for r in sc.rooms])
    outlines = [r.outline for r in sc.rooms]
    # The part of the plan the robot reaches from the kitchen (the fixture has no entrance:
    # the free space round the building is another piece); the living room is in it too.
    labels, _ = ndimage.label(imported.clearance >= ROBOT)
    reach = labels == labels[imported.world_to_cell(2.5, 2.4)]
    assert reach[imported.world_to_cell(5.0, 0.6)]
    seeds = range(12)
    grids, discs = {}, {}
    for seed in seeds:
        ep = sites.episode_scenario(sc, seed)
        plan, grid = ep.known_plan.occupied, ep.world.grid.occupied
        assert np.array_equal(plan, imported.occupied)  # the known plan is the imported map
        assert ep.world.grid.origin == imported.origin and grid.shape == plan.shape
        assert (grid >= plan).all()  # clutter only adds, on free cells of the plan ...
        assert not (grid & ~plan & ~inside).any()  # ... inside the rooms, not in the door
        D = room_distances(ep.world.grid, outlines, ep.world.robot.collision_radius, reach)
        assert np.isfinite(D).all(), seed  # every room still reachable through the door
        grids[seed], discs[seed] = grid, [(d.radius, d.waypoints) for d in ep.world.discs]
        assert 1 <= sum(d.motion == "patrol" for d in ep.world.discs) <= 4  # workers and drops
    assert all((grids[s] & ~imported.occupied).any() for s in seeds)  # every floor has clutter
    assert len({grids[s].tobytes() for s in seeds}) == len(seeds)  # a layout per seed
    sites._RECENT.clear()  # drawn again from scratch, in another order: the same floors
    for seed in reversed(seeds):
        ep = sites.episode_scenario(sc, seed)
        assert np.array_equal(ep.world.grid.occupied, grids[seed])
        assert [(d.radius, d.waypoints) for d in ep.world.discs] == discs[seed]
    # Rooms as start and goal regions, inherited through extends
    (out / "rooms-construction.yaml").write_text(
        "extends: scenario-construction.yaml\n"
        "episode: {start_regions: [Kitchen], goal_regions: ['0.02']}\n"
    )
    sc = load_scenario(out / "rooms-construction.yaml")
    sim = BatchSim(sites.episode_scenario(sc, 5).world, 4, seed=0)
    assert len(sim.start_cands) and len(sim.goal_cands)
    assert shapely.contains_xy(box(0.1, 0.1, 2.95, 3.9), *sim.start_cands.T).all()
    assert shapely.contains_xy(box(3.05, 0.1, 5.9, 3.9), *sim.goal_cands.T).all()


def test_render_labels_the_rooms(ifc_out):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from deconav.envs.render import _label_rooms

    sc = load_scenario(ifc_out[0] / "out" / "scenario.yaml")
    fig, ax = plt.subplots()
    _label_rooms(ax, sc.rooms)
    labels = {(t.get_text(), t.get_position()) for t in ax.texts}
    plt.close(fig)
    assert {t for t, _ in labels} == {"Kitchen", "Living"}
    for text, (x, y) in labels:
        room = next(r for r in sc.rooms if r.long_name == text)
        assert Polygon(room.outline).contains(Point(x, y))


def test_ifc_in_millimetres_gives_the_same_plan(ifc_out, tmp_path):
    src = _build_ifc(tmp_path / "flat-mm.ifc", length_unit="mm")
    import_map(src, tmp_path / "out", resolution=RES)
    mm = load_map_server(tmp_path / "out" / "map.yaml")
    m = load_map_server(ifc_out[0] / "out" / "map.yaml")
    assert mm.origin == pytest.approx(m.origin)
    assert (mm.occupied != m.occupied).sum() <= 0.002 * m.occupied.sum()


# ---------------------------------------------------------------------------------------------
# DXF


def _truth_dxf():
    lines = [((0, 0), (6, 0)), ((6, 0), (6, 4)), ((6, 4), (0, 4)), ((0, 4), (0, 0))]
    x, y0, w = DOOR
    lines += [((x, 0), (x, y0)), ((x, y0 + w), (x, 4))]
    shapes = [_wall(a, b, 0.2) for a, b in lines]
    ring = (
        Point(4.5, 1.5)
        .buffer(0.9, quad_segs=128)
        .difference(Point(4.5, 1.5).buffer(0.7, quad_segs=128))
    )
    a0, a1 = math.radians(200), math.radians(340)
    wedge = Polygon([(4.5, 1.5)] + [(4.5 + 2 * math.cos(a), 1.5 + 2 * math.sin(a))
                                    for a in np.linspace(a0, a1, 64)])  # fmt: skip
    shapes += [ring.intersection(wedge)]
    shapes += [Point(4.5, 3.2).buffer(0.15, quad_segs=64), box(2.05, 1.65, 2.35, 1.95)]
    shapes += [box(0.4, 1.2, 1.2, 1.8)]  # hatch
    h = 0.2 * math.sqrt(2)  # a 0.4 m square block turned 45 degrees at (1.2, 3.0)
    shapes += [Polygon([(1.2 - h, 3.0), (1.2, 3.0 - h), (1.2 + h, 3.0), (1.2, 3.0 + h)])]
    return shapely.union_all(shapes)


def _build_dxf(path, unit=1.0, insunits=6):
    doc = ezdxf.new(units=insunits)
    for name in ("WALLS", "COLUMNS", "ROOMS", "FURNITURE"):
        doc.layers.add(name)
    msp = doc.modelspace()

    def s(*p):
        return tuple(v / unit for v in p)

    x, y0, w = DOOR
    for a, b in [((0, 0), (6, 0)), ((6, 0), (6, 4)), ((6, 4), (0, 4)), ((0, 4), (0, 0)),
                 ((x, 0), (x, y0)), ((x, y0 + w), (x, 4))]:  # fmt: skip
        msp.add_line(s(*a), s(*b), dxfattribs={"layer": "WALLS"})
    msp.add_arc(s(4.5, 1.5), 0.8 / unit, 200, 340, dxfattribs={"layer": "WALLS"})
    msp.add_circle(s(4.5, 3.2), 0.15 / unit, dxfattribs={"layer": "COLUMNS"})
    msp.add_lwpolyline([s(2.05, 1.65), s(2.35, 1.65), s(2.35, 1.95), s(2.05, 1.95)], close=True,
                       dxfattribs={"layer": "COLUMNS"})  # fmt: skip
    hatch = msp.add_hatch(dxfattribs={"layer": "COLUMNS"})
    hatch.paths.add_polyline_path([s(0.4, 1.2), s(1.2, 1.2), s(1.2, 1.8), s(0.4, 1.8)])
    block = doc.blocks.new("COL")
    block.add_lwpolyline([s(-0.2, -0.2), s(0.2, -0.2), s(0.2, 0.2), s(-0.2, 0.2)], close=True)
    msp.add_blockref("COL", s(1.2, 3.0), dxfattribs={"layer": "COLUMNS", "rotation": 45})
    msp.add_lwpolyline([s(2, 2), s(5, 2), s(5, 3), s(2, 3)], close=True,
                       dxfattribs={"layer": "FURNITURE"})  # fmt: skip
    for (x0, x1), label in (((0.1, 2.9), "Kitchen"), ((3.05, 5.9), "Living")):
        msp.add_lwpolyline([s(x0, 0.1), s(x1, 0.1), s(x1, 3.9), s(x0, 3.9)], close=True,
                           dxfattribs={"layer": "ROOMS"})  # fmt: skip
        msp.add_text(label, dxfattribs={"layer": "ROOMS", "insert": s(0.5 * (x0 + x1), 0.5)})
    doc.saveas(path)
    return path


@pytest.mark.parametrize(("unit", "insunits", "flag"), [(1.0, 6, None), (0.001, 4, None),
                                                       (0.01, 0, "cm")])  # fmt: skip
def test_dxf_plan_matches_the_analytic_footprint(tmp_path, unit, insunits, flag):
    src = _build_dxf(tmp_path / "plan.dxf", unit, insunits)
    line = import_map(src, tmp_path / "out", resolution=RES, layers="walls,COLUMNS", units=flag,
                      wall_thickness=0.2, room_layer="ROOMS")  # fmt: skip
    assert "2 rooms" in line
    grid = load_map_server(tmp_path / "out" / "map.yaml")
    iou, extra, missed = _compare(grid, _truth_dxf())
    assert iou >= 0.95, iou
    assert extra <= math.sqrt(2) * RES and missed == 0
    x, y0, w = DOOR
    assert grid.clearance[grid.world_to_cell(x, y0 + 0.5 * w)] >= ROBOT
    sc = load_scenario(tmp_path / "out" / "scenario.yaml")
    assert sorted(r.name for r in sc.rooms) == ["Kitchen", "Living"]
    assert not grid.occupied[grid.world_to_cell(3.5, 2.5)]  # the FURNITURE layer is not read


def test_dxf_hatch_island_stays_free(tmp_path):
    """A hatched shaft wall with its shaft (an island): the ring is occupied, the shaft free."""
    doc = ezdxf.new(units=6)
    hatch = doc.modelspace().add_hatch(dxfattribs={"layer": "WALLS"})
    hatch.paths.add_polyline_path([(0, 0), (2, 0), (2, 2), (0, 2)], flags=1)  # external
    hatch.paths.add_polyline_path([(0.5, 0.5), (1.5, 0.5), (1.5, 1.5), (0.5, 1.5)], flags=0)
    doc.saveas(tmp_path / "shaft.dxf")
    import_map(tmp_path / "shaft.dxf", tmp_path / "out", resolution=RES, layers="WALLS")
    grid = load_map_server(tmp_path / "out" / "map.yaml")
    iou, extra, missed = _compare(grid, box(0, 0, 2, 2).difference(box(0.5, 0.5, 1.5, 1.5)))
    assert iou == 1.0 and not grid.occupied[grid.world_to_cell(1.0, 1.0)]


# ---------------------------------------------------------------------------------------------
# Bad input: one line, exit 2


def _cli_error(capsys, *argv):
    assert main(["import-map", *map(str, argv)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("deconav: error: ") and "\n" not in err
    return err


def test_bad_ifc_input(ifc_out, tmp_path, capsys):
    src = ifc_out[0] / "flat.ifc"
    fake = tmp_path / "notes.ifc"
    fake.write_text("these are not the building you are looking for\n")
    assert "not an IFC file" in _cli_error(capsys, fake, "--out", tmp_path / "o")
    err = _cli_error(capsys, src, "--out", tmp_path / "o", "--storey", "Attic")
    assert "no such storey" in err and "0 'Ground' (0.00 m), 1 'First' (3.00 m)" in err
    err = _cli_error(capsys, src, "--out", tmp_path / "o", "--cut-height", "3.2")
    assert "above the storey" in err
    assert not (tmp_path / "o").exists()  # nothing written on bad input


def test_cut_above_the_top_storey(tmp_path, capsys):
    m = A.new_model([("Only", 0.0)])
    storey = m.by_type("IfcBuildingStorey")[0]
    A.add_wall(m, storey, (0, 0), (4, 0), 0.2, 2.5)
    m.write(str(tmp_path / "one.ifc"))
    err = _cli_error(capsys, tmp_path / "one.ifc", "--out", tmp_path / "o", "--cut-height", "2.6")
    assert "above the storey" in err and "2.50 m" in err


def test_bad_dxf_input(tmp_path, capsys):
    src = _build_dxf(tmp_path / "plan.dxf")
    err = _cli_error(capsys, src, "--out", tmp_path / "o", "--layers", "A-WALL,S-COLS")
    assert "no layer A-WALL, S-COLS" in err and "COLUMNS, Defpoints, FURNITURE, ROOMS, WALLS" in err
    fake = tmp_path / "junk.dxf"
    fake.write_bytes(b"\x00\x01 not a drawing")
    assert "not a DXF file" in _cli_error(capsys, fake, "--out", tmp_path / "o", "--layers", "W")


def test_missing_extra_is_one_line(monkeypatch, tmp_path, capsys):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda n, *a: None if n == "ezdxf" else real(n, *a)
    )
    err = _cli_error(capsys, tmp_path / "plan.dxf", "--out", tmp_path / "o", "--layers", "W")
    assert "needs ezdxf" in err and "deconav[buildings]" in err


# ---------------------------------------------------------------------------------------------
# The sample building


@pytest.mark.slow
def test_sample_flat_every_room_reachable_through_its_doors(tmp_path):
    from deconav.buildings.checks import room_distances
    from deconav.buildings.sample import FLAT_ROOMS, sample_flat

    src = sample_flat(tmp_path / "flat.ifc")
    import_map(src, tmp_path / "ground", resolution=RES)
    sc = load_scenario(tmp_path / "ground" / "scenario.yaml")
    assert [r.long_name for r in sc.rooms] == [long for _, long, _ in FLAT_ROOMS]
    outlines = [r.outline for r in sc.rooms]
    D = room_distances(sc.world.grid, outlines, sc.world.robot.collision_radius)
    assert np.isfinite(D).all()
    # Through the doors, not around them: a robot wider than the 0.8-0.9 m doors reaches none.
    wide = room_distances(sc.world.grid, outlines, 0.5)
    assert np.isinf(wide[~np.eye(len(outlines), dtype=bool)]).all()
    # The loft's floor has the stair void: occupied, the rest of the loft free.
    import_map(src, tmp_path / "loft", storey="Loft", resolution=RES)
    loft = load_map_server(tmp_path / "loft" / "map.yaml")
    assert loft.occupied[loft.world_to_cell(10.6, 4.55)]
    assert not loft.occupied[loft.world_to_cell(6.0, 4.5)]


def test_buildings_imports_nothing_above_sim():
    import subprocess
    import sys

    code = (
        "import sys, deconav.buildings.command, deconav.buildings.ifc, deconav.buildings.dxf, "
        "deconav.buildings.checks, deconav.buildings.sample\n"
        "above = ('deconav.envs', 'deconav.agents', 'deconav.planners', 'deconav.evaluation', "
        "'deconav.cli')\n"
        "print(sorted(m for m in sys.modules if m.startswith(above)))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
