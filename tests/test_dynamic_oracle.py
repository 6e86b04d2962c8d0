"""The space-time search of benchmarks/dynamic_oracle.py: its kinematics are the simulator's, and
what it finds replays to the goal."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from deconav.envs.core import NavCore
from deconav.planners.spacetime import advance

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "dynamic_oracle.py"
_spec = importlib.util.spec_from_file_location("dynamic_oracle", _PATH)
oracle = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(oracle)


def test_kinematics_match_the_simulator():
    core = NavCore("env1-static", 64, seed=0)
    core.reset()
    rng = np.random.default_rng(0)
    cmd = np.c_[rng.uniform(0, 0.22, 64), rng.uniform(-2.0, 2.0, 64)]
    cmd[:8, 1] = 0.0  # straight lines too
    x, y, th = core.sim.pose.T.copy()
    core.sim.step(cmd)
    x2, y2, th2 = advance(x, y, th, cmd[:, 0], cmd[:, 1], core.world.episode.dt)
    np.testing.assert_allclose(np.c_[x2, y2, th2], core.sim.pose, atol=1e-9)


def test_disc_motion_ignores_the_robot():
    """What the search relies on: the discs move the same whatever the robot does."""
    a = NavCore("env1-dynamic", 1, seed=[3])
    b = NavCore("env1-dynamic", 1, seed=[3])
    a.reset()
    b.reset()
    for t in range(50):
        a.step(np.array([2]))  # v = 0, w = 0: stand still
        b.step(np.array([t % 15]))
    np.testing.assert_array_equal(a.sim.disc_pos, b.sim.disc_pos)


@pytest.mark.parametrize("scenario", ["env1-static", "env1-dynamic"])
def test_found_sequences_replay_to_the_goal(scenario):
    res = oracle.oracle(scenario, episodes=2, beam=2000)
    assert res["found_but_replay_failed"] == 0
    assert res["solved"] == 2  # suite seeds 0 and 1 have a solution
    assert 0 < res["mean_steps_solved"] < 400


def _head_on_scene():
    """env1's free corridor y = 0: robot at x = -1.5 facing the goal at x = +1.5, and a disc
    coming the other way down the corridor at 0.3 m/s; the other two discs parked in corners."""
    core = NavCore("env1-dynamic", 1, seed=[0])
    core.reset()
    s = core.sim
    s.pose[0] = (-1.5, 0.0, 0.0)
    s.goal[0] = (1.5, 0.0)
    s.disc_pos[0] = [(1.0, 0.0), (-1.6, 1.6), (1.6, -1.6)]
    s.disc_vel[0] = [(-0.3, 0.0), (0.0, 0.0), (0.0, 0.0)]
    s.disc_active[0] = True
    return core


def _drive(core, act, steps=200):
    for _ in range(steps):
        out = core.step(np.array([act()]))
        if out["outcome"][0]:
            return int(out["outcome"][0])
    return 0


def test_predictive_controller_dodges_a_disc_that_straight_driving_hits():
    from deconav.envs.core import COLLISION, SUCCESS
    from deconav.planners.spacetime import PredictiveController

    full_ahead = 2 * 5 + 2  # v = 0.22, w = 0
    assert _drive(_head_on_scene(), lambda: full_ahead) == COLLISION
    core = _head_on_scene()
    ctrl = PredictiveController(core)
    ctrl.reset({})
    assert _drive(core, lambda: ctrl.act(core.obs[0], {})) == SUCCESS
