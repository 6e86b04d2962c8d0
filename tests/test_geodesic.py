"""Geodesic distance fields, and the reward terms that use them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from deconav.envs.core import SUCCESS, NavCore
from deconav.sim.geodesic import GeodesicBank, GeodesicField
from deconav.sim.grid import OccupancyGrid, rasterize


def room_with_wall(resolution: float = 0.025) -> OccupancyGrid:
    """A 4 m x 4 m room with a wall from (0, -2) up to (0, 1): the way round is over its top."""
    shapes = [
        {"type": "rectangle", "center": [0.0, 2.05], "size": [4.2, 0.1]},
        {"type": "rectangle", "center": [0.0, -2.05], "size": [4.2, 0.1]},
        {"type": "rectangle", "center": [2.05, 0.0], "size": [0.1, 4.2]},
        {"type": "rectangle", "center": [-2.05, 0.0], "size": [0.1, 4.2]},
        {"type": "rectangle", "center": [0.0, -0.5], "size": [0.1, 3.0]},
    ]
    return rasterize((-2.1, -2.1, 2.1, 2.1), resolution, shapes)


def around_wall_top(start, corner=(-0.05, 1.0), r=0.2) -> float:
    """Shortest path from ``start`` (left of and below the wall top) to its mirror image across
    x = 0, around the wall's inflated top (a stadium cap of radius r over the 0.1 m thick end):
    a tangent to the left corner's circle, the arc up to its top, across the 0.1 m top edge, and
    the mirror image of the same on the right."""
    d = math.dist(start, corner)
    tangent = math.sqrt(d * d - r * r)
    to_start = math.atan2(start[1] - corner[1], start[0] - corner[0]) % (2 * math.pi)
    touch = to_start - math.acos(r / d)  # the tangent point on the far (west) side
    arc = r * (touch - math.pi / 2)
    return 2 * (tangent + arc) + 2 * abs(corner[0])


def test_open_room_distance_is_straight_line():
    grid = room_with_wall()
    field = GeodesicField(grid, clearance=0.2, resolution=0.025)
    d = field.compute(1.0, 1.5)
    pts = np.array([[1.0, -1.5], [1.5, 0.0], [0.6, 1.7]])
    expect = np.hypot(pts[:, 0] - 1.0, pts[:, 1] - 1.5)
    got = field.lookup(d, pts[:, 0], pts[:, 1])
    assert got == pytest.approx(expect, rel=0.01, abs=0.02)


def test_detour_around_a_wall_matches_the_analytic_path():
    grid = room_with_wall()
    start, goal = (-1.0, -1.0), (1.0, -1.0)
    exact = around_wall_top(start)  # 4.998 m
    field = GeodesicField(grid, clearance=0.2, resolution=0.025)
    got = float(field.lookup(field.compute(*goal), np.array([start[0]]), np.array([start[1]]))[0])
    straight = math.dist(start, goal)
    assert got > straight + 1.5  # the straight line is blocked
    # First-order fast marching on a 2.5 cm grid: within 2 % (about 3 cells).
    assert got == pytest.approx(exact, rel=0.02)


@pytest.mark.parametrize("case", ["wall", "disc"])
def test_optimal_length_is_within_one_percent_of_analytic_on_a_fine_map(case):
    """L* (what the path-difference ratio divides by) against the analytic shortest path, on a
    1 cm map: round the inflated top of a single wall, and round a single 0.3 m disc (inflated to
    R = 0.5 m: two tangents and the arc between them). On the scenarios' 2.5 cm maps the error is
    about 1.5 % (the test above): half of it is the obstacles' rasterisation itself."""
    res = 0.01
    if case == "wall":
        grid = room_with_wall(res)
        start, goal, exact = (-1.0, -1.0), (1.0, -1.0), around_wall_top((-1.0, -1.0))
    else:
        grid = rasterize((-2, -2, 2, 2), res, [{"type": "circle", "center": [0, 0], "radius": 0.3}])
        R, d = 0.5, 1.0
        exact = 2 * (math.sqrt(d * d - R * R) + R * (math.pi / 2 - math.acos(R / d)))
        start, goal = (-1.0, 0.0), (1.0, 0.0)
    field = GeodesicField(grid, clearance=0.2)
    got = float(field.lookup(field.compute(*goal), np.array([start[0]]), np.array([start[1]]))[0])
    assert got == pytest.approx(exact, rel=0.01)


def test_unreachable_region_is_infinite():
    grid = rasterize(
        (-1.0, -1.0, 1.0, 1.0),
        0.025,
        [{"type": "rectangle", "center": [0.0, 0.0], "size": [0.1, 2.0]}],  # splits the room
    )
    field = GeodesicField(grid, clearance=0.2, resolution=0.05)
    d = field.compute(-0.5, 0.0)
    assert np.isfinite(field.lookup(d, np.array([-0.6]), np.array([0.5]))).all()
    assert np.isinf(field.lookup(d, np.array([0.6]), np.array([0.5]))).all()


def test_a_bank_is_finite_where_the_robot_fits_but_the_march_does_not():
    """A slot 0.44 m wide in a wall: the robot (collision radius 0.2 m) drives through it, but
    no centre of the 10 cm marching grid in it is 0.2 m clear, so the far side is cut off from
    the goal and the field reads ``inf`` or NaN there (an infinite shaping reward for a robot that
    drove through). The bank's map is finite everywhere, no shorter than the straight line,
    and the field's own value wherever that is finite."""
    wall = [  # x = 0, from y = -1 to 1, with the slot y in (-0.22, 0.22)
        {"type": "rectangle", "center": [0.0, -0.61], "size": [0.1, 0.78]},
        {"type": "rectangle", "center": [0.0, 0.61], "size": [0.1, 0.78]},
    ]
    grid = rasterize((-1.0, -1.0, 1.0, 1.0), 0.01, wall)
    r, c = grid.world_to_cell(np.array([0.0]), np.array([0.0]))
    assert grid.clearance[r, c] >= 0.2  # the robot fits through the slot
    field = GeodesicField(grid, clearance=0.2, resolution=0.1)
    bank = GeodesicBank([field])
    bank.compute(0, -0.6, 0.0)
    x, y = np.meshgrid(np.linspace(-0.9, 0.9, 37), np.linspace(-0.15, 0.15, 7))
    x, y = x.ravel(), y.ravel()
    plain = field.lookup(field.compute(-0.6, 0.0), x, y)
    assert not np.isfinite(plain[x > 0.3]).any()  # inf, or NaN (inf times a zero weight)
    ours = bank.lookup(np.zeros(len(x), np.int64), x, y)
    assert np.isfinite(bank.maps).all()
    assert (ours >= np.hypot(x + 0.6, y) - 0.1).all()
    finite = np.isfinite(plain)
    assert finite.sum() > len(x) // 3 and np.array_equal(ours[finite], plain[finite])


def test_geodesic_progress_potential_uses_the_path_not_the_line():
    core = NavCore("env2-static", 16, seed=0, reward={"progress_metric": "geodesic"})
    core.reset()
    geo = core.goal_distance_for_reward(slice(None))
    euclid = core.sim.goal_dist
    assert (geo >= euclid - 0.05).all()  # a path is never shorter than the straight line
    assert (geo > euclid + 0.3).any()  # and in the maze it is often much longer
    phi = core.phi[:, 0]
    assert phi == pytest.approx(-core.config.reward.c_progress * geo)


def test_standing_still_earns_no_shaping_by_default():
    """With gamma < 1 a negative potential pays (1 - gamma) |Phi| a step for doing nothing."""
    core = NavCore("env1-static", 8, seed=0)
    core.reset()
    out = core.step(np.full(8, 2))  # v = 0, w = 0
    shaping = out["reward_progress"] + out["reward_heading"] + out["reward_clearance"]
    assert shaping == pytest.approx(np.zeros(8), abs=1e-9)
    assert out["reward"] == pytest.approx(np.full(8, -0.15))
    paid = NavCore("env1-static", 8, seed=0, reward={"gamma": 0.99})
    paid.reset()
    out = paid.step(np.full(8, 2))
    assert (out["reward_progress"] > 0).all()  # the exploit the default avoids


def test_optimal_length_bounds_every_episode():
    """L* (to the goal's tolerance disc) is never shorter than the straight line to that disc,
    and successful paths are never much shorter than L* (fast marching runs slightly long)."""
    from deconav.evaluation.evaluate import evaluate

    ev = evaluate("env2-static", "astar", episodes=12, seed=5)  # succeeds: ratios to check
    e = ev.episodes
    straight = np.hypot(*(e.start[:, :2] - e.goal).T) - 0.25  # the goal tolerance
    assert (ev.optimal_length >= straight - 0.02).all()
    assert (ev.optimal_length > straight + 0.3).any()  # walls in the way
    ratio = ev.path_ratio()
    assert len(ratio) == np.count_nonzero(e.outcome == SUCCESS) >= 10
    assert (ratio > -0.03).all()
    assert ev.summary()["path_ratio_mean"] == pytest.approx(ratio.mean())


def test_path_hint_points_along_the_shortest_path():
    """In the open the hint is the heading error to the goal; behind a wall it points round it."""
    core = NavCore("env1-static", 1, seed=0, path_hint=True)
    core.reset()
    assert core.single_observation_space.contains(core.obs[0])
    s = core.sim
    s.pose[0] = (-1.5, 0.0, 0.0)  # the corridor y = 0 between the blocks is free
    s.goal[0] = (1.5, 0.0)
    core.hint_fields.compute(0, 1.5, 0.0)
    assert core.path_heading([0])[0] == pytest.approx(0.0, abs=0.05)
    s.pose[0] = (-0.8, 0.25, math.pi / 2)  # just below the block at (-0.8, 0.8), facing it
    s.goal[0] = (-0.8, 1.5)
    core.hint_fields.compute(0, -0.8, 1.5)
    hint = core.path_heading([0])[0]
    assert abs(hint) > 0.5  # straight ahead is blocked: go round to one side


def test_a_march_stopped_early_keeps_the_values_of_the_whole_march():
    # Fast marching freezes cells in order of distance, so a march stopped at ``within`` holds,
    # in every cell it reached, the whole march's value, bitwise (the workers' routes rely on
    # it: sim/crowd.py).
    field = GeodesicField(room_with_wall(), clearance=0.2)
    rng = np.random.default_rng(4)
    tested = 0
    for _ in range(40):
        gx, gy = rng.uniform(-1.7, 1.7, 2)
        cell = int((gy - field.origin[1]) / field.res), int((gx - field.origin[0]) / field.res)
        if field.blocked[cell]:
            continue  # a goal inside an inflated obstacle
        whole = field.compute(gx, gy)
        part = field.compute(gx, gy, within=1.0)
        reached = np.isfinite(part)
        assert reached.any() and not reached.all()
        np.testing.assert_array_equal(part[reached], whole[reached])
        tested += 1
    assert tested >= 20
