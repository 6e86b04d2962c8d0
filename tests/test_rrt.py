"""RRT, RRT-Connect and RRT* (OMPL): narrow passages, clean failures, determinism, the CLI."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest

from deconav.cli import main
from deconav.planners.rrt import OMPLPlanner, segment_valid
from deconav.sim.grid import OccupancyGrid, rasterize

ALGOS = ["rrt", "rrt-connect", "rrt-star"]
RADIUS = 0.2
BOUNDS = (-1.6, -1.6, 1.6, 1.6)
WALLS = [
    {"type": "rectangle", "center": [0.0, 1.55], "size": [3.2, 0.1]},
    {"type": "rectangle", "center": [0.0, -1.55], "size": [3.2, 0.1]},
    {"type": "rectangle", "center": [1.55, 0.0], "size": [0.1, 3.2]},
    {"type": "rectangle", "center": [-1.55, 0.0], "size": [0.1, 3.2]},
]


def gap_room() -> OccupancyGrid:
    """A room split by a wall at x = 0 with one gap, 0.45 m wide, at y = 0.5."""
    wall = [
        {"type": "rectangle", "center": [0.0, -0.67], "size": [0.1, 1.86]},  # y up to 0.26
        {"type": "rectangle", "center": [0.0, 1.17], "size": [0.1, 0.86]},  # y from 0.74
    ]
    return rasterize(BOUNDS, 0.025, [*WALLS, *wall])


def min_clearance_along(grid: OccupancyGrid, path: np.ndarray) -> float:
    """The least cell clearance at points every 2 mm along every segment."""
    least = math.inf
    for a, b in zip(path[:-1], path[1:], strict=True):
        t = np.linspace(0.0, 1.0, max(2, int(math.dist(a, b) / 0.002) + 1))[:, None]
        xy = a + t * (b - a)
        r, c = grid.world_to_cell(xy[:, 0], xy[:, 1])
        least = min(least, float(grid.clearance[r, c].min()))
    return least


def test_gap_admits_only_the_bare_radius():
    """The case below is a real narrow passage: no margin fits through the gap."""
    grid = gap_room()
    X, Y = grid.cell_centers()
    in_gap = (np.abs(X) < 0.05) & (np.abs(Y - 0.5) < 0.2)
    assert RADIUS <= grid.clearance[in_gap].max() < RADIUS + 0.05


@pytest.mark.parametrize("algo", ALGOS)
def test_threads_narrow_gap_and_keeps_clear(algo):
    grid = gap_room()
    planner = OMPLPlanner(grid, RADIUS, algorithm=algo)
    assert planner.name == algo
    start, goal = (-1.0, -1.0), (1.0, -1.0)
    path = planner.plan(start, goal)
    assert path is not None and path.shape[1] == 2
    assert np.allclose(path[0], start) and np.allclose(path[-1], goal)
    assert min_clearance_along(grid, path) >= RADIUS  # never a cell the robot would hit
    # It crossed the wall through the gap.
    k = int(np.argmax(np.diff(np.sign(path[:, 0])) != 0))
    a, b = path[k], path[k + 1]
    y_cross = a[1] + (b[1] - a[1]) * (0.0 - a[0]) / (b[0] - a[0])
    assert 0.26 < y_cross < 0.74


@pytest.mark.parametrize("algo", ALGOS)
def test_open_room_keeps_the_first_margin(algo):
    grid = rasterize(BOUNDS, 0.025, [*WALLS, {"type": "circle", "center": [0, 0], "radius": 0.4}])
    path = OMPLPlanner(grid, RADIUS, algorithm=algo).plan((-1.0, -0.9), (1.0, 0.9))
    assert path is not None
    assert min_clearance_along(grid, path) >= RADIUS + 0.1


def test_narrow_gap_only_for_a_real_detour():
    """A short way through the 0.45 m gap, a long one through a wide opening at the top: the
    planner takes the gap (more than 1.25x shorter); with ``detour_tolerance=inf`` (the
    follower's recovery) the widest margin that has a path, through the opening."""
    wall = [
        {"type": "rectangle", "center": [0.0, -0.67], "size": [0.1, 1.86]},  # y up to 0.26
        {"type": "rectangle", "center": [0.0, 0.795], "size": [0.1, 0.11]},  # y 0.74 to 0.85
    ]
    grid = rasterize(BOUNDS, 0.025, [*WALLS, *wall])
    planner = OMPLPlanner(grid, RADIUS, algorithm="rrt-star")  # near-shortest at each margin
    start, goal = (-1.0, -1.0), (1.0, -1.0)
    short = planner.plan(start, goal)
    wide = planner.plan(start, goal, detour_tolerance=math.inf)
    assert short is not None and wide is not None
    assert short[:, 1].max() < 0.85 < wide[:, 1].max()
    assert min_clearance_along(grid, wide) >= RADIUS + 0.1


def enclosed_room() -> tuple[OccupancyGrid, tuple[float, float]]:
    """A room with the goal inside a closed ring."""
    ring_out = rasterize(BOUNDS, 0.025, [{"type": "circle", "center": [0.8, 0.8], "radius": 0.5}])
    ring_in = rasterize(BOUNDS, 0.025, [{"type": "circle", "center": [0.8, 0.8], "radius": 0.4}])
    room = rasterize(BOUNDS, 0.025, WALLS)
    occ = room.occupied | (ring_out.occupied & ~ring_in.occupied)
    return OccupancyGrid(occ, room.resolution, room.origin), (0.8, 0.8)


@pytest.mark.parametrize("algo", ALGOS)
def test_enclosed_goal_gives_none_at_once(algo):
    grid, goal = enclosed_room()
    planner = OMPLPlanner(grid, RADIUS, algorithm=algo, time_budget=0.3)
    t0 = time.perf_counter()
    assert planner.plan((-1.0, -1.0), goal) is None
    assert time.perf_counter() - t0 < 0.3  # the grid's components tell it without OMPL


@pytest.mark.parametrize("algo", ALGOS)
def test_ompl_timeout_gives_clean_none(algo):
    """Past the connectivity check, an unsolvable query ends at the time budget with None."""
    grid, goal = enclosed_room()
    planner = OMPLPlanner(grid, RADIUS, algorithm=algo, time_budget=0.2)
    valid = planner.levels[-1][1]
    t0 = time.perf_counter()
    assert planner._solve(valid, (-1.0, -1.0), goal) is None
    assert 0.15 < time.perf_counter() - t0 < 1.0


@pytest.mark.parametrize("algo", ALGOS)
def test_same_seed_same_path_whatever_ran_before(algo):
    grid = gap_room()
    a = OMPLPlanner(grid, RADIUS, algorithm=algo, seed=3)
    b = OMPLPlanner(grid, RADIUS, algorithm=algo, seed=3)
    q1, q2 = ((-1.0, -1.0), (1.0, -1.0)), ((-1.2, 1.2), (1.1, -0.3))
    first = a.plan(*q1)
    b.plan(*q2)
    assert np.array_equal(first, b.plan(*q1))
    assert np.array_equal(first, a.plan(*q1))


def test_seed_changes_the_raw_tree():
    grid = gap_room()
    raw = {"algorithm": "rrt", "simplify": False, "push_target": None}
    p0 = OMPLPlanner(grid, RADIUS, seed=0, **raw).plan((-1.0, -1.0), (1.0, -1.0))
    p1 = OMPLPlanner(grid, RADIUS, seed=1, **raw).plan((-1.0, -1.0), (1.0, -1.0))
    assert p0.shape != p1.shape or not np.allclose(p0, p1)


def test_start_inside_the_inflation_is_let_out():
    grid = gap_room()
    start = (-1.6 + 0.05 + 0.26, -1.0)  # 0.26 m from the left wall: inside every margin but 0
    r, c = grid.world_to_cell(*start)
    assert RADIUS < grid.clearance[r, c] < RADIUS + 0.1
    path = OMPLPlanner(grid, RADIUS).plan(start, (1.0, -1.0))
    assert path is not None and np.allclose(path[0], start)
    assert min_clearance_along(grid, path) >= RADIUS


def test_start_in_obstacle_or_off_map_gives_none():
    grid = gap_room()
    planner = OMPLPlanner(grid, RADIUS)
    assert planner.plan((0.0, -1.0), (1.0, -1.0)) is None  # inside the wall
    assert planner.plan((-5.0, 0.0), (1.0, -1.0)) is None


def test_unknown_algorithm_is_refused():
    with pytest.raises(ValueError, match="rrt-connect"):
        OMPLPlanner(gap_room(), RADIUS, algorithm="prm")


def test_segment_check_matches_dense_sampling():
    """The exact grid traversal rejects a segment iff some point along it is in an invalid cell."""
    rng = np.random.default_rng(0)
    ox, oy, res = -0.3, 0.2, 0.05
    for k in range(300):
        valid = rng.random((12, 15)) > 0.15
        x0, x1 = rng.uniform(ox, ox + 15 * res, 2)
        y0, y1 = rng.uniform(oy, oy + 12 * res, 2)
        if k % 4 == 0:
            y1 = y0  # along a row
        t = np.linspace(0.0, 1.0, 20001)
        c = np.floor((x0 + t * (x1 - x0) - ox) / res).astype(int)
        r = np.floor((y0 + t * (y1 - y0) - oy) / res).astype(int)
        assert segment_valid(valid, ox, oy, 1 / res, x0, y0, x1, y1) == bool(valid[r, c].all())


def test_cli_eval_rrt_connect_json(capsys):
    assert main(["eval", "env1-static", "rrt-connect", "--episodes", "5", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["controller"] == "rrt-connect" and summary["episodes"] == 5
    assert 0.8 <= summary["success_rate"] <= 1.0
