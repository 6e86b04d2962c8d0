"""A* against networkx, path validity, unreachable goals, and the pure-pursuit follower."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest

from deconav.planners.astar import _DC, _DR, AStarPlanner, astar_cells
from deconav.planners.follower import PurePursuit, arc_points
from deconav.sim.grid import OccupancyGrid, rasterize


def grid_graph(blocked: np.ndarray) -> nx.Graph:
    """The same 8-connected graph A* searches: no diagonal past an occupied side cell."""
    g = nx.Graph()
    rows, cols = blocked.shape
    for r in range(rows):
        for c in range(cols):
            if blocked[r, c]:
                continue
            g.add_node((r, c))
            for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
                vr, vc = r + dr, c + dc
                if not (0 <= vr < rows and 0 <= vc < cols) or blocked[vr, vc]:
                    continue
                if dr and dc and (blocked[r, vc] or blocked[vr, c]):
                    continue
                g.add_edge((r, c), (vr, vc), weight=math.sqrt(2) if dr and dc else 1.0)
    return g


@pytest.mark.parametrize("seed", range(12))
def test_astar_cost_equals_networkx_shortest_path(seed):
    rng = np.random.default_rng(seed)
    blocked = rng.random((14, 17)) < 0.3
    free = np.argwhere(~blocked)
    s, t = free[rng.choice(len(free), 2, replace=False)]
    ones = np.ones(blocked.shape)
    path, cost = astar_cells(blocked, ones, s[0], s[1], t[0], t[1], _DR, _DC)
    g = grid_graph(blocked)
    try:
        expect = nx.shortest_path_length(g, tuple(s), tuple(t), weight="weight")
    except nx.NetworkXNoPath:
        assert len(path) == 0 and math.isinf(cost)
        return
    assert cost == pytest.approx(expect)
    assert not blocked[path[:, 0], path[:, 1]].any()
    steps = np.abs(np.diff(path, axis=0))
    assert (steps.max(axis=1) == 1).all()  # 8-connected moves only
    assert tuple(path[0]) == tuple(s) and tuple(path[-1]) == tuple(t)


def room(shapes=()) -> OccupancyGrid:
    walls = [
        {"type": "rectangle", "center": [0.0, 1.55], "size": [3.2, 0.1]},
        {"type": "rectangle", "center": [0.0, -1.55], "size": [3.2, 0.1]},
        {"type": "rectangle", "center": [1.55, 0.0], "size": [0.1, 3.2]},
        {"type": "rectangle", "center": [-1.55, 0.0], "size": [0.1, 3.2]},
    ]
    return rasterize((-1.6, -1.6, 1.6, 1.6), 0.025, [*walls, *shapes])


def test_planned_path_keeps_clear_of_obstacles():
    grid = room([{"type": "rectangle", "center": [0.0, -0.3], "size": [0.1, 2.4]}])
    planner = AStarPlanner(grid, collision_radius=0.2)
    path = planner.plan((-1.0, -1.0), (1.0, -1.0))
    assert path is not None and len(path) >= 3  # round the wall, not through it
    # Every point along every segment keeps the collision radius.
    for a, b in zip(path[:-1], path[1:], strict=True):
        for t in np.linspace(0, 1, 50):
            x, y = a + t * (b - a)
            r, c = grid.world_to_cell(x, y)
            assert grid.clearance[r, c] >= 0.2 - grid.resolution
    assert path[:, 1].max() > 0.9  # it went over the wall's top end


def test_enclosed_goal_gives_none_quickly():
    grid = room([{"type": "circle", "center": [0.8, 0.8], "radius": 0.5}])
    # Carve the goal's pocket: a ring around a free centre cannot be reached.
    ring = (
        rasterize(
            (-1.6, -1.6, 1.6, 1.6), 0.025, [{"type": "circle", "center": [0.8, 0.8], "radius": 0.5}]
        ).occupied
        & ~rasterize(
            (-1.6, -1.6, 1.6, 1.6), 0.025, [{"type": "circle", "center": [0.8, 0.8], "radius": 0.4}]
        ).occupied
    )
    enclosed = OccupancyGrid(room().occupied | ring, grid.resolution, grid.origin)
    planner = AStarPlanner(enclosed, collision_radius=0.2)
    assert planner.plan((-1.0, -1.0), (0.8, 0.8)) is None


def test_pure_pursuit_reaches_waypoints_within_limits():
    pp = PurePursuit(v_max=0.22, w_max=1.5, lookahead=0.3)
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    pp.set_path(path)
    x, y, th = 0.0, 0.0, math.pi / 2  # start facing away from the first leg
    dt = 0.2
    visited = []
    for _ in range(400):
        v, w = pp.command(np.array([x, y, th]))
        assert 0.0 <= v <= 0.22 + 1e-12 and abs(w) <= 1.5 + 1e-12
        x += v * math.cos(th) * dt
        y += v * math.sin(th) * dt
        th += w * dt
        visited.append((x, y))
        if math.dist((x, y), path[-1]) < 0.1:
            break
    visited = np.array(visited)
    assert math.dist(visited[-1], path[-1]) < 0.1
    for wp in path[1:-1]:  # passes near every corner (pure pursuit cuts by < lookahead)
        assert np.hypot(*(visited - wp).T).min() < 0.3


def test_arc_points_match_fine_integration():
    pose = np.array([0.3, -0.2, 0.7])
    cmds = np.array([[0.22, 0.0], [0.11, 1.5], [0.0, -0.75], [0.2, -2.0]])
    times = np.array([0.1, 0.4, 0.6])
    got = arc_points(pose, cmds, times)
    for i, (v, w) in enumerate(cmds):
        x, y, th = pose
        n = 6000
        h = times[-1] / n
        marks = {int(round(t / h)): k for k, t in enumerate(times)}
        for step in range(1, n + 1):  # midpoint rule, fine steps
            x += v * math.cos(th + 0.5 * w * h) * h
            y += v * math.sin(th + 0.5 * w * h) * h
            th += w * h
            if step in marks:
                np.testing.assert_allclose(got[i, marks[step]], (x, y), atol=1e-6)


def test_astar_with_safe_tracker_threads_env2_gaps_without_collision():
    """env2-static has two 0.44 m diagonal gaps for a 0.40 m collision diameter; A* routes
    through them when that saves a detour. The tracker must never collide there, nor freeze
    (episode 278 once wedged the robot in a gap its discrete turns could not line up with)."""
    from deconav.envs.nav_env import DecoNavEnv
    from deconav.evaluation.rollout import make_controller, run_episode

    env = DecoNavEnv("env2-static")
    ctrl = make_controller("astar", env)
    outcomes = []
    for seed in [*range(20), 278]:
        r = run_episode(env, ctrl, seed=seed)
        assert r.min_clearance >= env.core.world.robot.collision_radius
        outcomes.append(r.outcome)
    assert outcomes.count("success") == len(outcomes)


def _replanner(scenario: str):
    from deconav.envs.nav_env import DecoNavEnv
    from deconav.evaluation.rollout import make_controller

    env = DecoNavEnv(scenario)
    return env, make_controller("astar-replan", env)


def test_replanner_hits_are_the_moving_discs_only():
    env, ctrl = _replanner("env1-static")
    for seed in range(5):  # a static room: every return is explained by the map
        _, info = env.reset(seed=seed)
        assert len(ctrl.hits(info["pose"])) == 0
    env, ctrl = _replanner("env1-dynamic")
    sim = env.core.sim
    seen = 0
    for seed in range(20):
        _, info = env.reset(seed=seed)
        hits = ctrl.hits(info["pose"])
        seen += len(hits)
        for h in hits:  # each hit lies on the surface of an active disc
            gap = np.hypot(*(sim.disc_pos[0] - h).T) - sim.disc_radius[0]
            assert np.abs(gap[sim.disc_active[0]]).min() < 0.03
    assert seen > 0


def test_replanner_estimates_a_blob_velocity():
    _, ctrl = _replanner("env1-dynamic")
    ctrl.reset({"pose": np.array([0.0, 0.0, 0.0]), "goal": np.array([1.0, 0.0])})
    arc = np.linspace(-0.6, 0.6, 5)
    blob = np.c_[1.0 + 0.15 * np.cos(np.pi + arc), 0.5 + 0.15 * np.sin(np.pi + arc)]
    v = np.array([0.25, -0.1])
    ctrl.velocities(blob)
    est = ctrl.velocities(blob + v * ctrl.dt)
    np.testing.assert_allclose(est, np.tile(v, (len(blob), 1)), atol=1e-9)


def test_replanning_collides_less_than_planning_once_among_moving_discs():
    from deconav.envs.nav_env import DecoNavEnv
    from deconav.evaluation.rollout import make_controller, run_episode

    env = DecoNavEnv("env1-dynamic")
    counts = {}
    for name in ("astar", "astar-replan"):
        ctrl = make_controller(name, env)
        outcomes = [run_episode(env, ctrl, seed=s).outcome for s in range(40)]
        counts[name] = outcomes.count("collision")
    assert counts["astar-replan"] < 0.75 * counts["astar"], counts


def test_render_draws_the_planned_and_replanned_paths(tmp_path):
    import imageio.v3 as iio

    from deconav.envs.nav_env import DecoNavEnv
    from deconav.evaluation.rollout import make_controller, render_episode, run_episode

    purple = np.array([0x94, 0x67, 0xBD])  # matplotlib's tab:purple, the path colour
    out = tmp_path / "astar.png"
    render_episode("env2-static", "astar", out, seed=27)  # a path that bends round walls
    img = iio.imread(out)[..., :3].astype(int)
    assert (np.abs(img - purple).sum(axis=-1) < 40).sum() > 50
    env = DecoNavEnv("env1-dynamic", render_mode="rgb_array")
    ctrl = make_controller("astar-replan", env)
    result = run_episode(env, ctrl, seed=2, record=True)
    assert len(ctrl.paths) >= result.steps // ctrl.replan_period  # replanned at its rate
    assert len(result.frames) == result.steps + 1
