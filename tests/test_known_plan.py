"""Planners on the known plan: a box the plan does not have, seen only through the lidar."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from deconav.envs.nav_env import DecoNavEnv
from deconav.envs.scenario import load_scenario
from deconav.evaluation.rollout import make_controller, run_episode
from deconav.planners.lidar import StaticMap
from deconav.sim.grid import rasterize

BOUNDS = (-5.1, -1.1, 5.1, 1.1)
WALLS = [
    {"type": "rectangle", "center": [0.0, 1.05], "size": [10.2, 0.1]},
    {"type": "rectangle", "center": [0.0, -1.05], "size": [10.2, 0.1]},
    {"type": "rectangle", "center": [5.05, 0.0], "size": [0.1, 2.2]},
    {"type": "rectangle", "center": [-5.05, 0.0], "size": [0.1, 2.2]},
]
# The box the plan does not have: from the lower wall to y = 0.2 across the straight line from
# start to goal, leaving a 0.8 m gap above it. 4.25 m from the start: beyond the lidar's 3.5 m.
BOX = {"type": "rectangle", "center": [0.0, -0.4], "size": [0.5, 1.2]}
BOX_X, BOX_Y = (-0.25, 0.25), (-1.0, 0.2)


@pytest.fixture(scope="module")
def corridor(tmp_path_factory):
    """A 10 m x 2 m corridor with the box on the true map, the corridor alone as the plan."""
    text = f"""
name: corridor-box
map:
  resolution: 0.025
  bounds: {list(BOUNDS)}
  shapes: {[*WALLS, BOX]}
episode:
  dt: 0.2
  max_steps: 600
  start_regions: [[-4.6, -0.1, -4.4, 0.1]]
  goal_regions: [[4.4, -0.1, 4.6, 0.1]]
"""
    path = tmp_path_factory.mktemp("corridor") / "corridor.yaml"
    path.write_text(text)
    sc = load_scenario(path)
    plan = rasterize(BOUNDS, 0.025, WALLS)
    assert sc.world.grid.occupied.sum() > plan.occupied.sum()  # the box is on the true map only
    return dataclasses.replace(sc, plan=plan)


def _box_gap(points: np.ndarray) -> np.ndarray:
    """Distance (m) of points ``(k, 2)`` from the box rectangle (0 inside it)."""
    dx = np.maximum(np.maximum(BOX_X[0] - points[:, 0], points[:, 0] - BOX_X[1]), 0.0)
    dy = np.maximum(np.maximum(BOX_Y[0] - points[:, 1], points[:, 1] - BOX_Y[1]), 0.0)
    return np.hypot(dx, dy)


def _dense(path: np.ndarray) -> np.ndarray:
    """Points every 1 cm along a polyline."""
    pts = [np.linspace(a, b, max(2, int(np.hypot(*(b - a)) / 0.01)))
           for a, b in zip(path[:-1], path[1:], strict=True)]  # fmt: skip
    return np.concatenate(pts)


def _episode(scenario, name: str, seed: int = 0):
    env = DecoNavEnv(scenario)
    ctrl = make_controller(name, env)
    return env, ctrl, run_episode(env, ctrl, seed=seed)


def test_known_plan_replanner_drives_into_the_box_returns_and_replans_round(corridor):
    env, ctrl, r = _episode(corridor, "astar-replan-known-plan")
    radius = env.core.world.robot.collision_radius
    assert r.outcome == "success", r
    assert r.min_clearance >= radius
    first = _dense(ctrl.paths[0])
    assert _box_gap(first).min() == 0.0  # the first plan runs straight through the box
    # It replanned round the box once the lidar saw it: the path it drove is clear of it.
    assert _box_gap(r.trail).min() >= radius
    clear_paths = [k for k, p in enumerate(ctrl.paths) if _box_gap(_dense(p)).min() >= radius]
    assert clear_paths and clear_paths[0] > 0
    # The first path round the box was planned with the box's returns in view, not before.
    trail_at = r.trail[min(clear_paths[0] * ctrl.replan_period, len(r.trail) - 1)]
    assert np.hypot(*(trail_at - (0.0, 0.2))) < env.core.world.lidar.range_max + 0.5


def test_true_map_replanner_plans_round_the_box_from_the_start(corridor):
    env, ctrl, r = _episode(corridor, "astar-replan")
    radius = env.core.world.robot.collision_radius
    assert r.outcome == "success"
    # Its first plan already keeps the box at the collision radius (the map has the box).
    assert _box_gap(_dense(ctrl.paths[0])).min() >= radius - 0.025
    assert _box_gap(r.trail).min() >= radius


def test_known_plan_tracker_stops_short_of_the_box_and_recovers_round_it(corridor):
    """A* planning once on the plan: its path runs into the box; the tracker sees the box's
    returns and keeps clear, and the stuck recovery plans round them."""
    env, ctrl, r = _episode(corridor, "astar-known-plan")
    radius = env.core.world.robot.collision_radius
    assert _box_gap(_dense(ctrl.paths[0])).min() == 0.0
    assert r.outcome == "success" and ctrl.replans >= 1
    assert _box_gap(r.trail).min() >= radius
    # The same planner on the true map, blind to its lidar, never needs to.
    _, blind, r2 = _episode(corridor, "astar")
    assert r2.outcome == "success" and blind.replans == 0


def test_box_returns_are_hits_on_the_plan_and_not_on_the_true_map(corridor):
    env = DecoNavEnv(corridor)
    known, true = (
        make_controller("astar-replan-known-plan", env),
        make_controller("astar-replan", env),
    )
    env.reset(seed=0)
    pose = np.array([-1.0, 0.0, 0.0])  # 0.75 m before the box, facing it
    sim = env.core.sim
    sim.ranges[0] = sim.scan(pose[:1], pose[1:2], pose[2:])[0]  # the scan from there
    hits = known.hits(pose)
    assert len(hits) >= 3 and _box_gap(hits).max() < 0.03  # every hit on the box's surface
    assert len(true.hits(pose)) == 0  # the true map explains them all


def test_static_map_reads_the_simulators_clearance_bitwise():
    env = DecoNavEnv("env2-static")
    rng = np.random.default_rng(0)
    x0, y0, x1, y1 = env.core.world.grid.extent
    x, y = rng.uniform(x0 - 0.3, x1 + 0.3, 500), rng.uniform(y0 - 0.3, y1 + 0.3, 500)
    ours = StaticMap(env.core.scenario.known_plan).static_clearance(x, y)
    np.testing.assert_array_equal(ours, env.core.sim.static_clearance(x, y))


def test_on_a_static_scenario_the_known_plan_is_the_map():
    """env2-static's known plan is its map and nothing else is there: no return is a hit, and
    A* on the plan drives A*'s episodes."""
    env = DecoNavEnv("env2-static")
    for seed in range(3):
        runs = [run_episode(env, make_controller(n, env), seed=seed)
                for n in ("astar", "astar-known-plan")]  # fmt: skip
        np.testing.assert_array_equal(runs[0].trail, runs[1].trail)
        assert runs[0].outcome == runs[1].outcome == "success"


def test_obstacle_discs_take_one_radius_per_point():
    """The costmap's obstacle discs: each point's cells are those whose centre lies within its
    own radius (counted by hand from the cell centres)."""
    from deconav.planners.astar import AStarPlanner

    grid = rasterize((-1.0, -1.0, 1.0, 1.0), 0.05, [])
    planner = AStarPlanner(grid, collision_radius=0.1)
    points, radii = np.array([[-0.5, -0.5], [0.4, 0.3]]), np.array([0.12, 0.31])
    marked = planner._discs(points, radii)
    X, Y = grid.cell_centers()
    expect = np.zeros(grid.shape, dtype=bool)
    for (x, y), r in zip(points, radii, strict=True):
        expect |= (X - x) ** 2 + (Y - y) ** 2 < r**2
    np.testing.assert_array_equal(marked, expect)
    assert marked.sum() == expect.sum() > 0


def test_scan_lookahead_sees_the_box_the_plan_lacks_when_the_simulator_hits_it(
    corridor, held_until_collision
):
    """Near the box, actions held from random poses collide in the simulator when the lookahead
    with ``lookahead_scan`` said (within a step: the box is sampled by the beams, the simulator
    reads a clearance grid), never later than it said; only where an arc meets a face of the box
    the scan does not see (round a corner) may it say too long. On the plan alone the lookahead
    misses the box."""
    from deconav.envs.core import NavCore

    opts = dict(action_lookahead=20, beams=72)
    core = NavCore(corridor, 1, seed=0, lookahead_scan=True, **opts)
    plain = NavCore(corridor, 1, seed=0, **opts)
    core.reset()
    rng, rows, s = np.random.default_rng(4), np.array([0]), core.sim
    compared, saw_box, exact = 0, 0, 0
    while saw_box < 60:
        # A free pose 0.25-1.0 m from the box, at a random heading, at rest.
        x, y = rng.uniform(-1.3, 1.3), rng.uniform(-0.85, 0.85)
        gap = _box_gap(np.array([[x, y]]))[0]
        if not 0.25 <= gap <= 1.0:
            continue
        s.pose[0], s.vel[0] = (x, y, rng.uniform(-np.pi, np.pi)), 0.0
        s.ranges[0] = s.scan(s.pose[0, :1], s.pose[0, 1:2], s.pose[0, 2:])[0]
        plain.sim.pose[0], plain.sim.vel[0] = s.pose[0], s.vel[0]
        predicted = core.action_survival(rows)[0] * 20
        on_plan = plain.action_survival(rows)[0] * 20
        assert np.all(predicted <= on_plan)  # more obstacles, never longer
        for a in rng.choice(15, 6, replace=False):
            held = held_until_collision(core, a, 20)
            if held is None:
                continue
            assert predicted[a] >= held - 1, (x, y, a, predicted[a], held)  # no false alarm
            if on_plan[a] > held + 1:  # a collision with the box, which the plan alone misses
                saw_box += 1
                exact += abs(predicted[a] - held) <= 1
            compared += 1
    assert exact >= 0.9 * saw_box, (exact, saw_box, compared)


def test_scan_lookahead_changes_nothing_where_the_map_and_discs_explain_every_return():
    """On env1-dynamic the map is the plan and every disc in range is tracked (the truth): no
    return is left over, so the lookahead with the scan equals the one without, exactly."""
    from deconav.envs.core import NavCore

    opts = dict(obstacle_tracks=3, action_lookahead=20, lookahead_switch=True, beams=72)
    cores = [NavCore("env1-dynamic", 4, seed=1, lookahead_scan=scan, **opts) for scan in (0, 1)]
    rng = np.random.default_rng(0)
    for core in cores:
        core.reset()
    for _ in range(100):
        actions = rng.integers(0, 15, 4)
        obs = [core.step(actions) and core.obs.copy() for core in cores]
        np.testing.assert_array_equal(obs[0], obs[1])
