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


def test_first_action_costs_in_the_open_are_the_distance_left_after_driving_straight():
    """No discs, goal 3 m straight ahead, 15 steps: the best sequence is full speed straight
    ahead all the way, so its first action costs exactly 3 - 15 * 0.22 * 0.2 m (Euclidean goal
    distance, so the answer is analytic) and every turning or slower start costs more."""
    from deconav.planners.spacetime import first_action_costs

    core = _head_on_scene()
    table = core.action_table
    full_ahead = 2 * 5 + 2
    cost = first_action_costs(
        (-1.5, 0.0, 0.0), (1.5, 0.0), table, core, 15,
        lambda t: (np.zeros((0, 2)), np.zeros(0)),
        lambda x, y: np.hypot(x - 1.5, y), beam_per_action=50,
    )  # fmt: skip
    assert cost.shape == (len(table),)
    assert np.argmin(cost) == full_ahead
    assert cost[full_ahead] == pytest.approx(3.0 - 15 * 0.22 * 0.2, abs=1e-9)
    slower = [a for a in range(len(table)) if table[a, 0] < table[full_ahead, 0]]
    assert (cost[slower] > cost[full_ahead] + 0.01).all()


def test_first_action_costs_rank_a_collision_course_last_and_drive_past_the_disc():
    from deconav.envs.core import SUCCESS
    from deconav.planners.spacetime import DIED, PredictiveController

    core = _head_on_scene()
    ctrl = PredictiveController(core)
    ctrl.reset({})
    # A disc 2.5 m ahead closing at 0.3 + 0.22 m/s: the search sees it 3 s ahead, every action
    # still has a way out now, so nothing costs DIED yet; driving the cheapest action each step
    # (what DAgger's teacher does) gets past it to the goal.
    assert (ctrl.action_costs(core.obs[0], {}) < DIED).all()
    assert _drive(core, lambda: int(np.argmin(ctrl.action_costs(core.obs[0], {})))) == SUCCESS


def test_first_action_costs_mark_actions_whose_every_sequence_collides():
    from deconav.planners.spacetime import DIED, first_action_costs

    core = _head_on_scene()
    # A disc that sits 0.3 m straight ahead and stays there: full speed ahead hits it at once
    # (0.044 m on, clearance 0.3 - 0.044 - r < 0.2), turning away on the spot does not.
    disc = (np.array([[-1.2, 0.0]]), np.array([0.06]))
    cost = first_action_costs(
        (-1.5, 0.0, 0.0), (1.5, 0.0), core.action_table, core, 15, lambda t: disc,
        lambda x, y: np.hypot(x - 1.5, y), beam_per_action=50,
    )  # fmt: skip
    full_ahead = 2 * 5 + 2
    assert cost[full_ahead] >= DIED
    assert cost.min() < DIED


def _drive_predictive(margin: float, steps: int):
    """Actions, closest approach to the oncoming disc (surface) and outcome of ``steps`` steps."""
    from deconav.planners.spacetime import PredictiveController

    core = _head_on_scene()
    ctrl = PredictiveController(core, margin=margin)
    ctrl.reset({})
    actions, closest, outcome = [], np.inf, 0
    for _ in range(steps):
        actions.append(ctrl.act(core.obs[0], {}))
        outcome = int(core.step(np.array([actions[-1]]))["outcome"][0])
        gap = np.hypot(*(core.sim.pose[0, :2] - core.sim.disc_pos[0, 0]))
        closest = min(closest, gap - core.sim.disc_radius[0, 0])
        if outcome:
            break
    return actions, closest, outcome


def test_predictive_margin_gives_the_disc_a_wider_berth():
    """The first pass of the oncoming disc (45 steps): measured 0.23 m surface to centre without
    a margin, 0.36 m with 0.1 m."""
    _, tight, out_tight = _drive_predictive(0.0, 45)
    _, wide, out_wide = _drive_predictive(0.1, 45)
    assert out_tight == 0 and out_wide == 0  # both still driving, neither hit
    assert wide >= tight + 0.05


def test_predictive_margin_is_dropped_when_nothing_survives_with_it():
    """With a 5 m margin no sequence survives the horizon, so every step falls back to the
    plain prediction: the same actions as no margin at all."""
    plain, _, _ = _drive_predictive(0.0, 30)
    huge, _, _ = _drive_predictive(5.0, 30)
    assert huge == plain


class _FixedPreference:
    """A stand-in policy that always ranks the actions the same way, full speed ahead first."""

    name = "fixed"

    def __init__(self, core, favourite: int):
        table = core.action_table
        # Then by speed, then by how little it turns: a plausible, deterministic ranking.
        self.scores = table[:, 0] * 10 - np.abs(table[:, 1])
        self.scores[favourite] = 100.0

    def reset(self, info):
        pass

    def action_scores(self, obs):
        return self.scores


def test_shield_vetoes_the_fatal_choice_and_leaves_safe_ones_alone():
    """Head-on with a disc: the policy's favourite (full speed ahead) collides when driven alone
    (see above). Shielded, the first choice is kept while the disc is far (nothing is vetoed on
    the first step), vetoed later, and the episode does not end in a collision (this policy
    never steers for the goal, so it may time out)."""
    from deconav.envs.core import COLLISION
    from deconav.planners.shield import ShieldedController

    full_ahead = 2 * 5 + 2
    core = _head_on_scene()
    shield = ShieldedController(core, _FixedPreference(core, full_ahead))
    shield.reset({})
    assert shield.act(core.obs[0], {}) == full_ahead
    assert shield.overrides == 0
    actions = []

    def act():
        actions.append(shield.act(core.obs[0], {}))
        return actions[-1]

    assert _drive(core, act) != COLLISION
    assert shield.overrides > 0
    assert shield.overrides == sum(a != full_ahead for a in actions)
    assert actions.count(full_ahead) > 0  # the policy's choice is taken whenever it is safe


def test_shield_needs_a_policy_and_its_options_are_checked(tmp_path):
    from deconav.cli import main

    model = "models/env1-static/ppo-s"
    assert main(["eval", "env1-static", "goal-seeker", "--episodes", "1", "--shield"]) == 2
    assert main(["eval", "env1-static", model, "--episodes", "1", "--shield-option", "x=1"]) == 2
    out = tmp_path / "r.md"
    args = ["eval", "env1-dynamic", model, "--episodes", "2", "--shield", "--report", str(out)]
    assert main(args) == 0
    assert "--shield" in out.read_text()
