"""Generated construction floors (issue 23): solvable, no clutter-made narrow passage,
deterministic per seed, structural invariants, per-episode layouts, bad parameters."""

from __future__ import annotations

import hashlib
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from deconav.envs import sites
from deconav.envs.scenario import _check_patrols, load_scenario
from deconav.envs.sites import HELD_OUT_SEED, check_training_seeds, episode_scenario, layout_of
from deconav.errors import DecoNavError
from deconav.sim import BatchSim
from deconav.sim.clutter import Plan, narrow_cells, stamp
from deconav.sim.geodesic import GeodesicField
from deconav.sim.grid import OccupancyGrid, rasterize, shape_mask
from deconav.sim.sites import FloorParams, draw_structure

R = 0.2  # the default robot's collision radius
W = 0.7  # the built-in site scenarios' narrowest passage
RES = 0.05


@pytest.fixture(scope="module")
def dynamic():
    return load_scenario("site-dynamic")


def _runs_narrow(occ: np.ndarray, res: float, lo: float, hi: float) -> np.ndarray:
    """Cells in a free run along a row or a column of length in [lo, hi) between two faces
    that face each other: an independent, axis-aligned test of the free width (the obstacle
    cell at each end and its two neighbours across the run are occupied, so a slanted edge or
    a disc's rim ending a run does not count; off the map counts as occupied)."""
    out = np.zeros_like(occ)
    for a, transpose in ((occ, False), (occ.T, True)):
        p = np.pad(a, 1, constant_values=True)
        mark = np.zeros_like(a)
        for i, row in enumerate(a):
            edges = np.flatnonzero(np.diff(np.r_[True, row, True].astype(np.int8)))
            for s, e in zip(edges[::2], edges[1::2], strict=True):
                faces = p[i : i + 3, s].all() and p[i : i + 3, e + 1].all()
                if faces and lo <= (e - s) * res < hi:
                    mark[i, s:e] = True
        out |= mark.T if transpose else mark
    return out


def _clutter_made_narrow(layout) -> np.ndarray:
    """Drivable cells of the floor (static clutter and dropped material) in a free run of
    2 r .. w - 1.5 cells that the plan does not have there."""
    occ = layout.grid.occupied.copy()
    for it in layout.drops:
        r0, c0, m = it.cells
        occ[r0 : r0 + m.shape[0], c0 : c0 + m.shape[1]] |= m
    g = OccupancyGrid(occ, layout.grid.resolution, layout.grid.origin)
    res = g.resolution
    lo, hi = 2 * R + res, W - 1.5 * res
    full = _runs_narrow(occ, res, lo, hi) & (g.clearance >= R)
    plan = _runs_narrow(layout.plan.occupied, res, lo, hi)
    return full & ~plan


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(seed=st.integers(0, 2**40))
def test_every_floor_is_solvable_and_keeps_its_narrowest_passage(dynamic, seed):
    e = episode_scenario(dynamic, seed)
    lay = e.layout
    assert lay.attempt < 8, "the clutter never passed its checks"
    # Clutter and dropped material make no free run narrower than the narrowest passage.
    assert not _clutter_made_narrow(lay).any()
    # The plan is the structure only: clutter lies on free plan cells.
    assert not (lay.plan.occupied & ~lay.grid.occupied).any()
    # Episodes drawn by the simulator are connected for the robot (finite geodesic distance).
    sim = BatchSim(e.world, 4, seed=seed)
    sim.reset()
    field = GeodesicField(e.world.grid, R)
    for i in range(4):
        d = field.compute(*sim.goal[i])
        assert np.isfinite(field.lookup(d, sim.pose[i, :1], sim.pose[i, 1:2])[0])
    # Every route of a worker or a cart keeps the disc off the static map (the loader's check).
    _check_patrols(e.world.grid, e.world.discs, Path("generated"))


def test_the_checks_catch_a_narrow_gap_and_spare_room_corners():
    """Hand-made truth: a box 0.5 m off a wall is a narrow passage for w = 0.7 (robot 0.4 m
    wide); 0.75 m is not, 0.3 m is closed to the robot; room corners are never narrow; two
    thin posts 0.5 m apart are."""
    res = 0.025

    def floor(*shapes):
        walls = [{"type": "rectangle", "center": [0, -2.05], "size": [4.2, 0.1]},
                 {"type": "rectangle", "center": [0, 2.05], "size": [4.2, 0.1]},
                 {"type": "rectangle", "center": [-2.05, 0], "size": [0.1, 4.2]},
                 {"type": "rectangle", "center": [2.05, 0], "size": [0.1, 4.2]}]  # fmt: skip
        return rasterize((-2.1, -2.1, 2.1, 2.1), res, walls + list(shapes))

    assert not narrow_cells(floor(), R, W).any()  # four corners
    for gap, narrow in ((0.5, True), (0.75, False), (0.3, False)):
        box = {"type": "rectangle", "center": [0, -2.0 + gap + 0.3], "size": [1.0, 0.6]}
        assert narrow_cells(floor(box), R, W).any() == narrow, gap
        assert (
            _runs_narrow(floor(box).occupied, res, 2 * R + res, W - 1.5 * res).any() or not narrow
        )
    posts = [{"type": "rectangle", "center": [x, 0], "size": [0.05, 0.05]} for x in (-0.275, 0.275)]
    assert narrow_cells(floor(*posts), R, W).any()


def _digest(layout) -> str:
    parts = [layout.grid.occupied.tobytes(), layout.plan.occupied.tobytes(), repr(layout.discs)]
    return hashlib.sha256(
        b"".join(p if isinstance(p, bytes) else p.encode() for p in parts)
    ).hexdigest()


def test_same_seed_same_floor_in_any_order_and_process(dynamic):
    seeds = [3, HELD_OUT_SEED + 5, 17]
    first = [layout_of(dynamic, s) for s in seeds]
    sites._RECENT.clear()  # no reuse: draw them again, in the other order
    again = [layout_of(dynamic, s) for s in reversed(seeds)][::-1]
    for a, b in zip(first, again, strict=True):
        assert a is not b and _digest(a) == _digest(b)
    assert first[0].grid.occupied.tobytes() != first[2].grid.occupied.tobytes()
    code = (
        "from deconav.envs.scenario import load_scenario; from deconav.envs.sites import layout_of;"
        "import tests.test_sites as t; sc = load_scenario('site-dynamic');"
        "layout_of(sc, 99); print(t._digest(layout_of(sc, 17)))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=Path(__file__).parent.parent)  # fmt: skip
    assert out.stdout.strip() == _digest(first[2])


@pytest.mark.parametrize("seed", [0, 1, 2, 5, 11, 1_000_000_001])
def test_structural_invariants(seed):
    p = FloorParams()
    s = draw_structure(seed, p, W)
    g, res = s.grid, p.resolution
    t = round(p.outer_wall / res)
    occ = g.occupied
    # The outer wall is closed: a full ring of outer_wall thickness.
    assert occ[:t].all() and occ[-t:].all() and occ[:, :t].all() and occ[:, -t:].all()
    x0, y0, x1, y1 = s.interior
    assert (
        p.size[0] - res <= x1 - x0 <= p.size[1] + res
        and p.size[0] - res <= y1 - y0 <= p.size[1] + res
    )
    for d in s.doors:
        assert p.door_width[0] - 1e-9 <= d.width <= p.door_width[1] + 1e-9
        # On the raster: free across the wall over the opening, wall on both sides of it.
        along = np.arange(d.lo + res / 2, d.hi, res)
        xs, ys = (
            (along, np.full_like(along, d.at))
            if d.axis == "x"
            else (np.full_like(along, d.at), along)
        )
        r, c = g.world_to_cell(xs, ys)
        assert not occ[r, c].any()
        for end in (d.lo - res / 2, d.hi + res / 2):
            er, ec = g.world_to_cell(*((end, d.at) if d.axis == "x" else (d.at, end)))
            assert occ[er, ec]
    for x, y, side in s.columns:
        gx, gy, dx, dy = s.column_grid
        assert abs((x - gx) / dx - round((x - gx) / dx)) < 1e-6
        assert abs((y - gy) / dy - round((y - gy) / dy)) < 1e-6
        assert p.column_size[0] - res <= side <= p.column_size[1] + res
        r, c = g.world_to_cell(x, y)
        assert occ[r, c]
    for rx0, ry0, rx1, ry1 in s.rooms:
        assert min(rx1 - rx0, ry1 - ry0) >= min(p.room_min, p.corridor_width[0]) - 1e-9
    # The shapes are the plan: rasterised by the loader they give the same grid, bitwise.
    x0, x1, y0, y1 = g.extent
    assert (rasterize((x0, y0, x1, y1), res, s.shapes()).occupied == occ).all()
    # And no narrow cell: doors and corridors are at least the narrowest passage.
    assert not narrow_cells(g, R, W).any()


def test_stamped_items_are_the_loaders_cells():
    g = OccupancyGrid(np.zeros((120, 140), bool), 0.05, (-3.0, -2.5))
    rng = np.random.default_rng(4)
    for _ in range(30):
        if rng.random() < 0.5:
            shape = {"type": "rectangle", "center": list(rng.uniform(-2, 2, 2)),
                     "size": list(rng.uniform(0.02, 2, 2)), "angle": float(rng.uniform(0, 180))}  # fmt: skip
        else:
            shape = {"type": "circle", "center": list(rng.uniform(-2, 2, 2)),
                     "radius": float(rng.uniform(0.01, 0.6))}  # fmt: skip
        r0, c0, m = stamp(shape, g)
        full = np.zeros(g.shape, bool)
        full[r0 : r0 + m.shape[0], c0 : c0 + m.shape[1]] = m
        assert (full == shape_mask(g, shape)).all()


def test_clutter_on_a_map_server_file(tmp_path):
    from deconav.sim.grid import load_map_server, save_map_server
    from deconav.sim.layout import clutter_on

    env2 = load_scenario("env2-static").world.grid
    path = save_map_server(env2, tmp_path / "room.yaml")
    grid = load_map_server(path)
    lay = clutter_on(grid, 4)
    assert (lay.plan.occupied == grid.occupied).all() and lay.items
    assert not (narrow_cells(lay.grid, R, W) & ~Plan(grid, R, W).narrow).any()
    (tmp_path / "site.yaml").write_text("name: mine\nmap: {map_server: room.yaml}\nclutter: {}\n")
    sc = load_scenario(tmp_path / "site.yaml")
    assert sc.site is not None and sc.site.floor is None
    assert (episode_scenario(sc, 4).world.grid.occupied == lay.grid.occupied).all()


def test_clutter_on_a_users_plan():
    sc = load_scenario("floor20-construction")
    base = load_scenario("floor20-static").world.grid
    e = episode_scenario(sc, HELD_OUT_SEED)
    lay = e.layout
    assert (lay.plan.occupied == base.occupied).all()
    assert len(lay.items) > 5 and (lay.grid.occupied & ~base.occupied).any()
    plan = Plan(base, R, W)
    made = narrow_cells(e.world.grid, R, W) & ~plan.narrow
    assert not made.any()
    assert any(d.motion == "patrol" and d.speed[1] > 0 for d in e.world.discs)


def test_env_draws_the_seeds_layout():
    from deconav.envs.nav_env import DecoNavEnv

    env = DecoNavEnv("site-static")
    o1, _ = env.reset(seed=HELD_OUT_SEED + 1)
    g1 = env.core.world.grid.occupied.copy()
    o2, _ = env.reset(seed=HELD_OUT_SEED + 2)
    o3, _ = env.reset(seed=HELD_OUT_SEED + 1)
    assert (env.core.world.grid.occupied == g1).all() and np.array_equal(o1, o3)
    assert layout_of(env.scenario, HELD_OUT_SEED + 1).grid.occupied.tobytes() == g1.tobytes()
    env.reset()  # no seed: a training seed
    assert env.layout_seed < HELD_OUT_SEED


def test_training_seeds_stay_below_the_held_out_range():
    check_training_seeds(0, HELD_OUT_SEED)
    with pytest.raises(DecoNavError, match="held out"):
        check_training_seeds(HELD_OUT_SEED - 10, 11)
    with pytest.raises(DecoNavError):
        check_training_seeds(-1, 5)


BAD = [
    ("map: {generator: site, size: [-4, 8]}", "map.size"),
    ("map: {generator: site, door_width: [0.8, 2.5]}", "map.door_width"),
    ("map: {generator: site}\nclutter: {pallets: 2.0}", "clutter.pallets"),
    ("map: {generator: site}\nclutter: {narrowest_passage: 0.3}", "clutter.narrowest_passage"),
    ("map: {generator: site}\ncrowd: {workers: [3, 1]}", "crowd.workers"),
    ("map: {generator: maze}", "map.generator"),
    ("map: {generator: site, rooms: 3}", "map.rooms"),
]


@pytest.mark.parametrize(("text", "field"), BAD)
def test_bad_generator_parameters_are_one_line_naming_file_and_field(tmp_path, capsys, text, field):
    from deconav.cli import main

    path = tmp_path / "bad.yaml"
    path.write_text(f"name: bad\n{text}\n")
    with pytest.raises(DecoNavError, match=field.replace(".", r"\.")):
        load_scenario(path)
    # Through the command line: exit 2, one line naming the file and the field.
    assert main(["eval", str(path), "goal-seeker", "--episodes", "1"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and field in lines[0]


def test_bad_parameters_through_the_installed_command(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("name: bad\nmap: {generator: site, door_width: [0.8, 2.5]}\n")
    proc = subprocess.run(
        [sys.executable, "-m", "deconav.cli", "sites", "--scenario", str(path), "--out",
         str(tmp_path / "x.png")], capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and "map.door_width" in lines[0]


def test_contact_sheet(tmp_path):
    from PIL import Image

    from deconav.cli import main

    out = tmp_path / "sheet.png"
    assert main(["sites", "--seed", "3", "--grid", "2x1", "--out", str(out)]) == 0
    with Image.open(out) as img:
        a = np.asarray(img.convert("RGB"))
    orange = (a[..., 0] > 200) & (a[..., 1] > 100) & (a[..., 1] < 180) & (a[..., 2] < 80)
    assert a.shape[1] > a.shape[0] and orange.any() and (a.sum(-1) < 100).any()
    assert main(["sites", "--grid", "0x3", "--out", str(out)]) == 2
    assert math.isclose(a.shape[1] / a.shape[0], 2.0, rel_tol=0.1)
