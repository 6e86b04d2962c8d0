"""Lidar ray casts against analytic answers (walls, boxes, discs), and the simulator's sensor model.

Static ranges must match the exact geometry within one grid cell; disc ranges are analytic in the
simulator, so they must match to rounding.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from deconav.sim import (
    BatchSim,
    DiscSpec,
    EpisodeSpec,
    LidarSpec,
    OccupancyGrid,
    WorldSpec,
    rasterize,
    scan,
)

RES = 0.025
ROOM_HALF = 2.0  # inner faces of the room walls at +-2 m


def room_shapes(half=ROOM_HALF, t=0.1):
    side = 2 * (half + t)
    return [
        {"type": "rectangle", "center": [0.0, half + t / 2], "size": [side, t]},
        {"type": "rectangle", "center": [0.0, -half - t / 2], "size": [side, t]},
        {"type": "rectangle", "center": [half + t / 2, 0.0], "size": [t, side]},
        {"type": "rectangle", "center": [-half - t / 2, 0.0], "size": [t, side]},
    ]


@pytest.fixture(scope="module")
def room_grid():
    b = ROOM_HALF + 0.1
    return rasterize((-b, -b, b, b), RES, room_shapes())


@pytest.fixture(scope="module")
def room(room_grid):
    return WorldSpec(room_grid, lidar=LidarSpec(beams=36, range_min=0.12, range_max=3.5))


@pytest.fixture(scope="module")
def wall_grid():
    # One straight wall whose face is the line x = 2.0 (on a cell boundary), |y| <= 4.
    shape = {"type": "rectangle", "center": [2.25, 0.0], "size": [0.5, 8.0]}
    return rasterize((-2.0, -4.0, 2.5, 4.0), RES, [shape])


@pytest.fixture(scope="module")
def empty():
    grid = rasterize((-6.0, -6.0, 6.0, 6.0), RES, [])
    return WorldSpec(grid, lidar=LidarSpec(range_max=3.5))


# --------------------------------------------------------------------------------------------
# Analytic truth


def box_range(x, y, ang, half=ROOM_HALF):
    """Distance from (x, y) inside the square [-half, half]^2 to its boundary along ``ang``."""
    c, s = np.cos(ang), np.sin(ang)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (half - x) / c, np.where(c < 0, (-half - x) / c, np.inf))
        ty = np.where(s > 0, (half - y) / s, np.where(s < 0, (-half - y) / s, np.inf))
    return np.minimum(tx, ty)


def disc_range(x, y, ang, cx, cy, r):
    """First intersection of the ray with the disc, inf if it misses (sensor outside the disc)."""
    dx, dy = np.cos(ang), np.sin(ang)
    fx, fy = x - cx, y - cy
    b = fx * dx + fy * dy
    c = fx * fx + fy * fy - r * r
    disc = b * b - c
    t = -b - np.sqrt(np.maximum(disc, 0.0))
    return np.where((disc >= 0) & (t >= 0), t, np.inf)


def one_beam(world, x, y, ang, discs=None):
    """Ranges of single beams at world angles ``ang`` (the pose's heading is arbitrary)."""
    x, y, ang = np.broadcast_arrays(*(np.atleast_1d(np.asarray(v, float)) for v in (x, y, ang)))
    heading = np.full(x.shape, 0.7)  # beam offset = world angle - heading
    out = np.empty(x.shape)
    for k in range(x.size):
        out[k] = scan(world, [x[k]], [y[k]], [heading[k]], discs, np.array([ang[k] - 0.7]))[0, 0]
    return out


# --------------------------------------------------------------------------------------------
# Static map


@pytest.mark.parametrize("d", [2.0, 1.7, 0.45])
@pytest.mark.parametrize("deg", [0.0, 10.0, -25.0, 40.0, -55.0, 60.0])
def test_wall_at_angle(wall_grid, d, deg):
    world = WorldSpec(wall_grid, lidar=LidarSpec(range_max=6.0))
    a = math.radians(deg)
    for y0 in (-0.3, 0.0, 0.29):  # the hit point stays on the wall, |y| < 4
        assert abs(y0 + d * math.tan(a)) < 3.9
        r = one_beam(world, 2.0 - d, y0, a)[0]
        assert r == pytest.approx(d / math.cos(a), abs=RES)


def test_wall_head_on_from_many_headings(wall_grid):
    """Beam 0 points along the heading; others rotate counter-clockwise from it."""
    world = WorldSpec(wall_grid, lidar=LidarSpec(beams=8, range_max=6.0))
    r = scan(world, [0.5], [0.0], [0.0])[0]
    assert r[0] == pytest.approx(1.5, abs=RES)  # ahead
    assert r[1] == pytest.approx(1.5 * math.sqrt(2), abs=RES)  # 45 deg left
    assert r[7] == pytest.approx(1.5 * math.sqrt(2), abs=RES)  # 45 deg right
    assert r[2] == pytest.approx(4.0, abs=RES)  # straight left: the top edge of the map
    # Turn the robot by +90 deg: the wall is now on its right, beam 6 (270 deg).
    r90 = scan(world, [0.5], [0.0], [math.pi / 2])[0]
    assert r90[6] == pytest.approx(1.5, abs=RES)
    assert r90[0] == pytest.approx(4.0, abs=RES)


def test_range_max_boundary(wall_grid):
    world = WorldSpec(wall_grid, lidar=LidarSpec(range_max=3.5))
    assert one_beam(world, 2.0 - 3.45, 0.0, 0.0)[0] == pytest.approx(3.45, abs=RES)
    assert one_beam(world, 2.0 - 3.6, 0.0, 0.0)[0] == 3.5  # wall beyond range: a miss
    assert one_beam(world, 2.0 - 3.5 - 2 * RES, 0.0, 0.0)[0] == 3.5


def test_room_random_poses_match_ray_box(room):
    rng = np.random.default_rng(1)
    n = 300
    x = rng.uniform(-1.9, 1.9, n)
    y = rng.uniform(-1.9, 1.9, n)
    th = rng.uniform(-math.pi, math.pi, n)
    ranges = scan(room, x, y, th)  # the scenario's 36 beams
    assert ranges.shape == (n, 36)
    ang = th[:, None] + np.arange(36)[None, :] * (2 * math.pi / 36)
    truth = np.minimum(box_range(x[:, None], y[:, None], ang), 3.5)
    err = ranges - truth
    assert np.abs(err).max() <= RES, f"worst beam off by {np.abs(err).max():.4f} m"
    assert np.all(ranges[truth >= 3.5] == 3.5)


def test_empty_map_misses_return_range_max_exactly(empty):
    rng = np.random.default_rng(2)
    x = rng.uniform(-2.0, 2.0, 50)
    y = rng.uniform(-2.0, 2.0, 50)
    th = rng.uniform(-math.pi, math.pi, 50)
    r = scan(empty, x, y, th, beam_offsets=np.linspace(0, 2 * math.pi, 90, endpoint=False))
    assert np.all(r == 3.5)


def test_pose_inside_clutter_returns_zero(room):
    # Inside the right wall, on the frame just off the map, and far off the map.
    for x, y in [(2.05, 0.3), (2.09, -2.09), (2.11, 0.0), (10.0, 10.0)]:
        assert np.all(scan(room, [x], [y], [0.3]) == 0.0), (x, y)
    # Inside a disc.
    discs = np.array([[0.5, 0.5, 0.3]])
    assert np.all(scan(room, [0.6], [0.4], [1.0], discs=discs) == 0.0)
    # Just outside both: positive ranges.
    assert np.all(scan(room, [1.95], [0.3], [0.3]) > 0.0)


def test_thin_diagonal_wall_stops_every_beam():
    u = np.array([math.cos(math.pi / 4), math.sin(math.pi / 4)])
    nrm = np.array([-u[1], u[0]])
    wall = {"type": "segment", "start": list(-2.5 * u), "end": list(2.5 * u), "thickness": 0.001}
    world = WorldSpec(rasterize((-3, -3, 3, 3), RES, [wall]), lidar=LidarSpec(range_max=5.0))
    rng = np.random.default_rng(3)
    n = 2000
    along = rng.uniform(-1.5, 1.5, n)
    off = rng.uniform(0.1, 1.0, n)
    p = along[:, None] * u - off[:, None] * nrm
    ang = math.atan2(nrm[1], nrm[0]) + rng.uniform(-0.5, 0.5, n)
    r = scan(world, p[:, 0], p[:, 1], ang, beam_offsets=np.array([0.0]))[:, 0]
    truth = off / (np.cos(ang) * nrm[0] + np.sin(ang) * nrm[1])  # distance to the centre line
    assert np.abs(r - truth).max() <= 2 * RES


def _slab_ranges(occupied, res, origin, x, y, ang, rmax):
    """Exact entry distance of each ray into any occupied cell, by intersecting it with every
    cell's square (the slab method): an independent reference for the lidar's march."""
    rows, cols = np.nonzero(occupied)
    x0 = origin[0] + cols * res
    y0 = origin[1] + rows * res
    out = np.full(len(x), rmax)
    for k in range(len(x)):
        dx, dy = math.cos(ang[k]), math.sin(ang[k])
        with np.errstate(divide="ignore", invalid="ignore"):
            tx = np.sort(np.c_[(x0 - x[k]) / dx, (x0 + res - x[k]) / dx], axis=1)
            ty = np.sort(np.c_[(y0 - y[k]) / dy, (y0 + res - y[k]) / dy], axis=1)
        enter = np.maximum(tx[:, 0], ty[:, 0])
        leave = np.minimum(tx[:, 1], ty[:, 1])
        hit = (enter <= leave) & (leave >= 0)
        if hit.any():
            out[k] = min(rmax, max(0.0, enter[hit].min()))
    return out


def _env2_beams_and_truth(lidar_method):
    """Our ranges and the slab truth for 100 random poses x 24 beams in cluttered env2 (on the
    grid with corner-only gaps closed, which is what the lidar sees)."""
    from deconav.envs.scenario import load_scenario
    from deconav.sim.grid import close_diagonal_gaps

    world = load_scenario("env2-static").world
    framed = world.grid.framed()
    occupied = close_diagonal_gaps(framed.occupied)
    rng = np.random.default_rng(11)
    free = np.argwhere(world.grid.clearance >= 0.05)
    n = 100
    cells = free[rng.choice(len(free), n)]
    x = world.grid.origin[0] + (cells[:, 1] + rng.uniform(0, 1, n)) * world.grid.resolution
    y = world.grid.origin[1] + (cells[:, 0] + rng.uniform(0, 1, n)) * world.grid.resolution
    th = rng.uniform(-math.pi, math.pi, n)
    ours = scan(world, x, y, th, lidar_method=lidar_method).ravel()
    offsets = world.lidar.offsets
    ang = (th[:, None] + offsets[None, :]).ravel()
    truth = _slab_ranges(occupied, framed.resolution, framed.origin, np.repeat(x, len(offsets)),
                         np.repeat(y, len(offsets)), ang, world.lidar.range_max)  # fmt: skip
    return ours, truth, framed.resolution


def test_edge_ranges_are_the_exact_entry_into_the_first_occupied_cell():
    """The default lidar intersects beams with the grid's boundary edges: exact, to rounding."""
    ours, truth, _ = _env2_beams_and_truth("edges")
    np.testing.assert_allclose(ours, truth, rtol=0, atol=1e-9)


def test_march_ranges_against_exact_entry_into_the_first_occupied_cell():
    """The grid march (for maps with too many edges): a beam never stops short of the first
    occupied cell by more than the final bisection's 1/8 cell, and at least 99 % are within 1/8
    cell of it. The rest read too far: a sampled march can step past the corner of a cell the
    ray only clips (0.38 % of beams on env2)."""
    ours, truth, res = _env2_beams_and_truth("march")
    err = (ours - truth) / res
    assert err.min() >= -0.125 - 1e-9
    assert np.mean(np.abs(err) <= 0.125 + 1e-9) >= 0.99


def test_auto_takes_edges_on_shipped_maps_and_march_on_a_speckled_one():
    from deconav.envs.scenario import load_scenario

    for name in ("env1-static", "env2-dynamic", "floor20-static"):
        assert BatchSim(load_scenario(name).world, 1, seed=0).lidar_method == "edges"
    # A scanned map full of single-cell speckle: thousands of tiny edges in every tile.
    rng = np.random.default_rng(0)
    occ = rng.random((400, 400)) < 0.02
    # Its free pockets are small: no goal 1.5 m from a start (placement refuses that), so none.
    world = WorldSpec(
        OccupancyGrid(occ, RES, (-5.0, -5.0)), lidar=LidarSpec(range_max=3.5),
        episode=EpisodeSpec(min_goal_distance=0.0),
    )  # fmt: skip
    assert BatchSim(world, 1, seed=0).lidar_method == "march"
    with pytest.raises(ValueError, match="lidar method"):
        BatchSim(world, 1, seed=0, lidar_method="raytrace")


@pytest.mark.parametrize("method", ["edges", "march"])
def test_batchsim_scan_uses_its_own_maps_and_equals_module_scan(method):
    """:meth:`BatchSim.scan` reuses the maps the simulator built (no rebuild per call); it must
    give exactly what the module-level :func:`scan` builds from scratch, discs included."""
    from deconav.envs.scenario import load_scenario

    world = load_scenario("env2-static").world
    sim = BatchSim(world, 1, seed=0, lidar_method=method)
    rng = np.random.default_rng(3)
    xs, ys, ths = rng.uniform(-2, 2, 50), rng.uniform(-2, 2, 50), rng.uniform(-3, 3, 50)
    discs = np.array([[0.5, 0.5, 0.2], [-1.0, 0.3, 0.15]])
    np.testing.assert_array_equal(
        sim.scan(xs, ys, ths, discs), scan(world, xs, ys, ths, discs, lidar_method=method)
    )


def test_approximate_bearing_error_is_within_its_bound():
    from deconav.sim.kernels import _ATAN_ERR, _atan2_approx

    rng = np.random.default_rng(4)
    ang = np.r_[rng.uniform(-math.pi, math.pi, 5000), np.arange(-4, 5) * math.pi / 4]
    r = np.r_[rng.uniform(1e-3, 10.0, 5000), np.ones(9)]
    got = np.array(
        [_atan2_approx(q * math.sin(a), q * math.cos(a)) for a, q in zip(ang, r, strict=True)]
    )
    err = np.abs((got - ang + math.pi) % (2 * math.pi) - math.pi)
    assert err.max() < 0.8 * _ATAN_ERR


def test_boundary_edges_of_hand_made_grids():
    from deconav.sim.edges import boundary_edges

    # One occupied cell at row 1, col 2 of a 3 x 4 grid, 0.5 m cells, origin (-1, 0).
    occ = np.zeros((3, 4), dtype=bool)
    occ[1, 2] = True
    edges, axis = boundary_edges(occ, 0.5, (-1.0, 0.0))
    got = sorted(zip(axis.tolist(), map(tuple, edges.tolist()), strict=True))
    # The cell spans x in [0, 0.5], y in [0.5, 1.0].
    assert got == [
        (0, (0.0, 0.5, 1.0, 1.0)),  # left side: occupied toward +x
        (0, (0.5, 0.5, 1.0, -1.0)),  # right side: occupied toward -x
        (1, (0.5, 0.0, 0.5, 1.0)),  # bottom: occupied toward +y
        (1, (1.0, 0.0, 0.5, -1.0)),  # top: occupied toward -y
    ]
    # A 2 x 3 block gives 4 merged runs, and a free hole inside a block gives its own 4.
    occ = np.zeros((6, 6), dtype=bool)
    occ[1:3, 1:4] = True
    edges, axis = boundary_edges(occ, 1.0, (0.0, 0.0))
    assert len(edges) == 4
    assert sorted((edges[:, 2] - edges[:, 1]).tolist()) == [2.0, 2.0, 3.0, 3.0]
    occ = np.ones((5, 5), dtype=bool)
    occ[2, 2] = False
    edges, _ = boundary_edges(occ, 1.0, (0.0, 0.0))
    assert len(edges) == 4 and np.all(edges[:, 2] - edges[:, 1] == 1.0)


@pytest.mark.parametrize("name", ["env2-static", "floor20-static"])
def test_every_edge_a_cast_would_test_is_in_its_tile_list(name):
    """Tiles may list extra edges, never miss one that a beam from a point of the tile could
    hit: in range, and seen from its free side (the cast skips an edge from its occupied side).
    Points include tile boundaries, where rounding picks either tile, and points beyond the
    tiled extent, which the cast serves from the outer tiles."""
    from deconav.envs.scenario import load_scenario
    from deconav.sim.slots import lidar_maps

    world = load_scenario(name).world
    framed = world.grid.framed()
    _, ix = lidar_maps(framed, 3.5, "edges")
    x0, y0, inv_tile, cols, rows = ix.geometry
    cols, rows, tile = int(cols), int(rows), 1.0 / inv_tile
    rng = np.random.default_rng(2)
    ext = framed.extent
    px = rng.uniform(ext[0] - 0.3, ext[1] + 0.3, 1500)
    py = rng.uniform(ext[2] - 0.3, ext[3] + 0.3, 1500)
    px[:500] = x0 + rng.integers(0, cols + 1, 500) * tile  # on vertical tile boundaries
    py[500:1000] = y0 + rng.integers(0, rows + 1, 500) * tile  # on horizontal ones
    e, vertical = ix.edges, ix.axis == 0
    ex0 = np.where(vertical, e[:, 0], e[:, 1])
    ex1 = np.where(vertical, e[:, 0], e[:, 2])
    ey0 = np.where(vertical, e[:, 1], e[:, 0])
    ey1 = np.where(vertical, e[:, 2], e[:, 0])
    dropped = 0
    for x, y in zip(px, py, strict=True):
        d = np.hypot(np.clip(x, ex0, ex1) - x, np.clip(y, ey0, ey1) - y)
        gap = e[:, 0] - np.where(vertical, x, y)
        faces = gap * e[:, 3] >= 0.0  # the cast's own test, negated
        # The cast's tile lookup, clamped to the tile grid.
        c = min(max(int((x - x0) * inv_tile), 0), cols - 1)
        r = min(max(int((y - y0) * inv_tile), 0), rows - 1)
        k = r * cols + c
        listed = set(ix.index[ix.start[k] : ix.start[k + 1]].tolist())
        assert set(np.flatnonzero((d <= 3.5) & faces).tolist()) <= listed
        dropped += len(set(np.flatnonzero((d <= 3.5) & ~faces).tolist()) - listed)
    assert dropped > 0  # tiles do leave out edges that face away: the cull is in effect


@pytest.mark.parametrize("name", ["env2-dynamic", "floor20-static"])
def test_tile_table_holds_each_tiles_edges_vertical_first(name):
    """The cast reads a tile's edges from ``tile_edges`` and takes those before ``split`` for
    vertical lines: the table must be the tile lists' edges, with the axes so ordered."""
    from deconav.envs.scenario import load_scenario

    e = BatchSim(load_scenario(name).world, 1).edge_index
    np.testing.assert_array_equal(e.tile_edges, e.edges[e.index].T)
    axis = e.axis[e.index]
    for k in range(len(e.start) - 1):
        lo, split, hi = e.start[k], e.split[k], e.start[k + 1]
        assert lo <= split <= hi
        assert (axis[lo:split] == 0).all() and (axis[split:hi] == 1).all()
    assert (e.split > e.start[:-1]).any() and (e.split < e.start[1:]).any()  # both axes occur


@pytest.mark.parametrize("name", ["env2-dynamic", "floor20-static"])
def test_tiled_ranges_are_bitwise_those_of_one_tile_holding_every_edge(name):
    """Tiling (range and facing culls) only skips edges the cast would skip: the ranges of a
    random walk equal, bit for bit, those from a single tile that lists every edge."""
    from deconav.envs.scenario import load_scenario
    from deconav.sim.edges import tile_index

    world = load_scenario(name).world
    tiled, single = BatchSim(world, 64, seed=3), BatchSim(world, 64, seed=3)
    e = tiled.edge_index
    x0, y0 = e.geometry[0], e.geometry[1]
    one = tile_index(e.edges, e.axis, (x0, y0, x0 + 1.0, y0 + 1.0), 1e9, tile=1e9)
    assert one.start[-1] == len(e.edges)  # one tile, every edge
    single.slots.write(0, dataclasses.replace(single.layout(0), edges=one))
    single.__dict__.pop("_kernel_arg_tuples", None)  # the stacks may have grown
    rng = np.random.default_rng(0)
    for sim in (tiled, single):
        sim.reset()
    for _ in range(150):
        cmd = np.c_[rng.uniform(0, 0.22, 64), rng.uniform(-1.5, 1.5, 64)]
        for sim in (tiled, single):
            sim.step(cmd)
        np.testing.assert_array_equal(tiled.ranges, single.ranges)
        done = tiled.collided | tiled.reached | tiled.truncated
        if done.any():
            for sim in (tiled, single):
                sim.reset(done)


@pytest.mark.parametrize("n_edges", [0, 1, 2, 5, 8])
def test_every_beam_edge_loop_equals_a_plain_minimum(n_edges):
    """The compiled loop takes edges two at a time (an odd last one with itself): its ranges must be
    the plain minimum over edges of the hit distances, beam by beam, for even and odd counts
    and an empty range, against a NumPy reference written without the loop's tricks."""
    from deconav.sim import kernels

    rng = np.random.default_rng(n_edges)
    scans_with_hits = 0
    for _ in range(20):
        lo = rng.uniform(-2.0, 1.0, n_edges)
        table = np.stack(  # rows pos, lo, hi, side: lines u = pos for lo <= v <= hi
            [rng.uniform(-2.0, 2.0, n_edges), lo, lo + rng.uniform(0.1, 2.0, n_edges),
             rng.choice([-1.0, 1.0], n_edges)]
        )  # fmt: skip
        u, v = rng.uniform(-1.0, 1.0, 2)
        ang = rng.uniform(-np.pi, np.pi) + np.arange(24) * 2 * np.pi / 24
        du, dv = np.cos(ang), np.sin(ang)
        inv = np.where(du != 0.0, 1.0 / du, 0.0)
        t = np.full(24, 3.5)
        kernels._edges_every_beam(*table, 0, n_edges, u, v, inv, dv, t)
        want = np.full(24, 3.5)
        for pos, e_lo, e_hi, side in table.T:
            dist = (pos - u) * inv  # along each beam to the line
            at = v + dist * dv
            hit = (side * inv > 0) & (dist >= 0) & (at >= e_lo) & (at <= e_hi)
            want = np.where(hit, np.minimum(want, dist), want)
        np.testing.assert_allclose(t, want, rtol=0, atol=1e-12)
        scans_with_hits += bool((t < 3.5).any())
    assert scans_with_hits >= (5 if n_edges else 0)  # the edges are hit: a real test


@pytest.mark.parametrize("name", ["env2-static", "floor20-static"])
def test_dense_batchsim_scans_equal_testing_every_edge_against_every_beam(name):
    """The simulator tests each edge only against the beams in its angular window (from
    approximate bearings, with slack); the ranges must be what testing every beam gives
    (``scan``)."""
    import dataclasses

    from deconav.envs.scenario import load_scenario

    sc = load_scenario(name)
    for beams in (7, 24, 64, 360, 2000):
        lidar = dataclasses.replace(sc.world.lidar, beams=beams, range_min=0.0)
        world = dataclasses.replace(sc.world, lidar=lidar)
        sim = BatchSim(world, 200, seed=1)
        sim.reset()
        for _ in range(5):
            sim.step(np.tile([0.2, 0.7], (200, 1)))
        full = scan(world, sim.pose[:, 0], sim.pose[:, 1], sim.pose[:, 2])
        np.testing.assert_allclose(sim.ranges, full, rtol=0, atol=1e-6)  # float32 ranges


@pytest.mark.parametrize("method", ["edges", "march"])
@pytest.mark.parametrize("anti", [False, True])
def test_one_pixel_diagonal_grid_stops_every_beam(anti, method):
    """A raw grid (as from a map_server image) whose wall cells touch only at corners."""
    n = 200
    occ = np.eye(n, dtype=bool)
    if anti:
        occ = occ[:, ::-1]
    grid = OccupancyGrid(occ, RES, (-n * RES / 2, -n * RES / 2))
    world = WorldSpec(grid, lidar=LidarSpec(range_max=5.0))
    # The wall runs along y = x (or y = -x) through the map centre.
    u = np.array([1.0, -1.0 if anti else 1.0]) / math.sqrt(2)
    nrm = np.array([-u[1], u[0]])
    rng = np.random.default_rng(5)
    m = 3000
    along = rng.uniform(-1.5, 1.5, m)
    off = rng.uniform(0.1, 0.8, m)
    side = rng.choice([-1.0, 1.0], m)  # start on either side of the wall
    p = along[:, None] * u - (side * off)[:, None] * nrm
    ang = np.arctan2(side * nrm[1], side * nrm[0]) + rng.uniform(-0.6, 0.6, m)
    r = scan(world, p[:, 0], p[:, 1], ang, beam_offsets=np.array([0.0]), lidar_method=method)
    r = r[:, 0]
    cos_inc = np.cos(ang) * side * nrm[0] + np.sin(ang) * side * nrm[1]
    truth = off / cos_inc  # to the wall's centre line
    # Measured across the wall: the cells covering the line reach 0.71 cell from it, a cell
    # added to close a corner gap 1.41 cells, plus the march's 1/8 cell. Crucially no beam
    # crosses the line: the chain of cells covers it completely.
    across = (r - truth) * cos_inc / RES
    assert across.max() <= 0.5, "a beam went through the wall"
    assert across.min() >= -1.75


# --------------------------------------------------------------------------------------------
# Discs (analytic in the simulator)


def test_disc_head_on(empty):
    discs = np.array([[2.0, 0.0, 0.3]])
    assert one_beam(empty, 0.0, 0.0, 0.0, discs)[0] == pytest.approx(1.7, abs=1e-9)
    # From another side and heading.
    discs = np.array([[-1.0, 1.5, 0.25]])
    ang = math.atan2(1.5 - 0.2, -1.0 - 0.4)
    d = math.hypot(1.5 - 0.2, -1.0 - 0.4)
    assert one_beam(empty, 0.4, 0.2, ang, discs)[0] == pytest.approx(d - 0.25, abs=1e-9)


@pytest.mark.parametrize("r", [0.15, 0.4])
def test_disc_tangent_beams(empty, r):
    for sign in (1.0, -1.0):
        near = 2.0 - math.sqrt(r * r - (r - 1e-3) ** 2)
        hit = one_beam(empty, 0.0, 0.0, 0.0, np.array([[2.0, sign * (r - 1e-3), r]]))[0]
        assert hit == pytest.approx(near, abs=1e-9)
        miss = one_beam(empty, 0.0, 0.0, 0.0, np.array([[2.0, sign * (r + 1e-3), r]]))[0]
        assert miss == 3.5


def test_disc_behind_or_out_of_range_misses(empty):
    discs = np.array([[2.0, 0.0, 0.3]])
    assert one_beam(empty, 0.0, 0.0, math.pi, discs)[0] == 3.5  # pointing away
    assert one_beam(empty, 0.0, 0.0, math.pi / 2, discs)[0] == 3.5  # sideways
    far = np.array([[3.9, 0.0, 0.3]])  # front face at 3.6 > range_max
    assert one_beam(empty, 0.0, 0.0, 0.0, far)[0] == 3.5


def test_random_discs_match_analytic(room):
    rng = np.random.default_rng(4)
    n = 200
    x = rng.uniform(-1.8, 1.8, n)
    y = rng.uniform(-1.8, 1.8, n)
    th = rng.uniform(-math.pi, math.pi, n)
    discs = np.array([[0.5, -0.4, 0.3], [-1.0, 1.0, 0.15], [1.2, 1.3, 0.5]])
    keep = np.ones(n, bool)
    for cx, cy, r in discs:
        keep &= np.hypot(x - cx, y - cy) > r + 0.01
    x, y, th = x[keep], y[keep], th[keep]
    ranges = scan(room, x, y, th, discs=discs)
    ang = th[:, None] + np.arange(36)[None, :] * (2 * math.pi / 36)
    truth = box_range(x[:, None], y[:, None], ang)
    for cx, cy, r in discs:
        truth = np.minimum(truth, disc_range(x[:, None], y[:, None], ang, cx, cy, r))
    truth = np.minimum(truth, 3.5)
    assert np.abs(ranges - truth).max() <= RES
    # Beams whose first hit is a disc are exact.
    disc_first = np.zeros_like(truth, dtype=bool)
    for cx, cy, r in discs:
        disc_first |= disc_range(x[:, None], y[:, None], ang, cx, cy, r) < np.minimum(
            box_range(x[:, None], y[:, None], ang) - 2 * RES, 3.5
        )
    assert disc_first.sum() > 100
    np.testing.assert_allclose(ranges[disc_first], truth[disc_first], atol=1e-9)


# --------------------------------------------------------------------------------------------
# BatchSim's sensor model


def fixed_pose_sim(world, poses, seed=0):
    """A BatchSim whose robots sit at ``poses`` (after reset), not moving."""
    poses = np.asarray(poses, float)
    sim = BatchSim(world, len(poses), seed=seed)
    sim.reset()
    sim.pose[:] = poses
    return sim


@pytest.mark.parametrize("beams", [36, 360])  # 360: discs are cast on their angular window
def test_batchsim_sees_moving_disc(room_grid, beams):
    spec = DiscSpec(motion="bounce", radius=0.2, speed=(0.25, 0.25), count=1)
    world = WorldSpec(room_grid, lidar=LidarSpec(beams=beams), discs=[spec])
    poses = [[0.0, 0.0, 0.4], [-1.0, 0.5, -2.0], [1.2, -1.2, 3.0], [0.3, 1.1, 0.0]]
    placed = np.array([[1.0, 0.5], [-0.3, 0.1], [0.6, -0.7], [-0.6, 1.3]])
    sim = fixed_pose_sim(world, poses)
    sim.disc_pos[:, 0] = placed
    sim.disc_active[:] = True
    for _ in range(3):
        sim.step(np.zeros((4, 2)))
        np.testing.assert_allclose(sim.pose, poses, atol=1e-12)  # zero command: no motion
        moved = np.hypot(*(sim.disc_pos[:, 0] - placed).T)
        assert np.all(moved > 0.01)  # the disc really moves ...
        x, y, th = (np.asarray(poses)[:, k, None] for k in range(3))
        ang = th + world.lidar.offsets[None, :]
        cx, cy = sim.disc_pos[:, 0, 0, None], sim.disc_pos[:, 0, 1, None]
        truth = np.minimum(box_range(x, y, ang), disc_range(x, y, ang, cx, cy, 0.2))
        truth = np.clip(truth, 0.12, 3.5)
        # ... and the ranges follow it (analytic against its *current* position).
        assert np.abs(sim.ranges - truth).max() <= RES
        disc_beams = disc_range(x, y, ang, cx, cy, 0.2) < box_range(x, y, ang) - 2 * RES
        assert disc_beams.any(axis=1).all()
        np.testing.assert_allclose(sim.ranges[disc_beams], truth[disc_beams], atol=1e-5)
    # Deactivating the disc removes it from the scan.
    sim.disc_active[:] = False
    sim.step(np.zeros((4, 2)))
    truth = np.clip(box_range(x, y, ang), 0.12, 3.5)
    assert np.abs(sim.ranges - truth).max() <= RES


def test_windowed_disc_casting_equals_testing_every_beam(room_grid):
    """Dense scans test a disc only against the beams of its angular window; the result must be
    what testing every beam gives (``scan``), tangent and near-range cases included."""
    from deconav.sim.kernels import WINDOW_BEAMS

    spec = DiscSpec(motion="bounce", radius=0.15, speed=(0.2, 0.3), count=4)
    world = WorldSpec(room_grid, lidar=LidarSpec(beams=WINDOW_BEAMS * 6, range_max=3.5),
                      discs=[spec])  # fmt: skip
    sim = BatchSim(world, 64, seed=3)
    sim.reset()
    rng = np.random.default_rng(0)
    for _ in range(20):
        sim.step(np.c_[rng.uniform(0, 0.22, 64), rng.uniform(-2, 2, 64)])
        for i in range(0, 64, 7):
            discs = np.c_[sim.disc_pos[i], np.full(4, 0.15)][sim.disc_active[i]]
            x, y, th = sim.pose[i]
            full = np.clip(scan(world, [x], [y], [th], discs=discs)[0], 0.12, 3.5)
            np.testing.assert_allclose(sim.ranges[i], full, rtol=0, atol=1e-5)


def test_batchsim_range_min_and_range_max(room):
    # Robot 5 cm from the right wall: the beam ahead is clipped up to range_min; the beam behind
    # runs 3.95 m to the left wall, beyond range_max.
    sim = fixed_pose_sim(room, [[1.95, 0.0, 0.0], [0.0, 0.0, 0.0]])
    sim.step(np.zeros((2, 2)))
    assert sim.ranges.dtype == np.float32
    assert sim.ranges[0, 0] == np.float32(0.12)
    assert sim.ranges[0, 18] == np.float32(3.5)
    assert sim.collided[0] and not sim.collided[1]
    assert sim.ranges[1, 0] == pytest.approx(2.0, abs=RES)
    assert sim.ranges.min() >= np.float32(0.12) and sim.ranges.max() <= np.float32(3.5)
    # Noise-free BatchSim ranges are scan()'s ranges clipped to [range_min, range_max].
    ref = scan(room, sim.pose[:, 0], sim.pose[:, 1], sim.pose[:, 2])
    np.testing.assert_allclose(sim.ranges, np.clip(ref, 0.12, 3.5), atol=1e-6)


def test_batchsim_inside_disc_reads_range_min(room_grid):
    spec = DiscSpec(motion="bounce", radius=0.3, speed=(0.0, 0.0), count=1)
    world = WorldSpec(room_grid, lidar=LidarSpec(beams=12), discs=[spec])
    sim = fixed_pose_sim(world, [[0.0, 0.0, 0.0]])
    sim.disc_pos[0, 0] = (0.1, 0.05)
    sim.disc_active[:] = True
    sim.step(np.zeros((1, 2)))
    assert np.all(sim.ranges == np.float32(0.12))
    assert sim.collided[0] and sim.clearance[0] == 0.0


def _stats_sim(room_grid, **lidar):
    world = WorldSpec(room_grid, lidar=LidarSpec(beams=36, range_max=3.5, **lidar))
    sim = BatchSim(world, 64, seed=11)
    sim.reset()
    ref = scan(world, sim.pose[:, 0], sim.pose[:, 1], sim.pose[:, 2])
    samples = []
    for _ in range(10):
        sim.step(np.zeros((64, 2)))
        samples.append(sim.ranges.astype(float).copy())
    return ref, np.array(samples)


def test_noise_std_is_honoured(room_grid):
    ref, samples = _stats_sim(room_grid, noise_std=0.05)
    hits = (ref > 0.5) & (ref < 3.0)  # far from both clips
    assert hits.sum() > 1000
    resid = (samples - ref[None])[:, hits]
    assert abs(resid.mean()) < 0.005
    assert resid.std() == pytest.approx(0.05, rel=0.2)
    # Successive readings differ (fresh noise each step), misses carry no noise.
    assert np.all(samples[0][hits] != samples[1][hits])
    misses = ref >= 3.5
    assert misses.any()
    assert np.all(samples[:, misses] == np.float32(3.5))


def test_dropout_probability_is_honoured(room_grid):
    ref, samples = _stats_sim(room_grid, dropout=0.25)
    hits = (ref > 0.2) & (ref < 3.4)
    assert hits.sum() > 1000
    dropped = samples[:, hits] == np.float32(3.5)
    assert dropped.mean() == pytest.approx(0.25, abs=0.03)
    # Beams that were not dropped are the noise-free ranges.
    kept = ~dropped
    expected = np.broadcast_to(ref[hits], dropped.shape)
    np.testing.assert_allclose(samples[:, hits][kept], expected[kept], atol=1e-5)


def test_no_noise_means_repeatable_ranges(room):
    sim = fixed_pose_sim(room, [[0.3, -0.2, 1.0]] * 2)
    sim.step(np.zeros((2, 2)))
    first = sim.ranges.copy()
    sim.step(np.zeros((2, 2)))
    np.testing.assert_array_equal(sim.ranges, first)
    np.testing.assert_array_equal(first[0], first[1])
