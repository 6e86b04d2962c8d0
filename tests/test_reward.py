"""Rewards against hand computation: eq. 10, the potential terms of eq. 11-14 and their signs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from deconav.envs import DecoNavEnv, RewardConfig, reward_config
from deconav.errors import ConfigError

FORWARD, LEFT, RIGHT, STOP = 12, 4, 0, 2  # (0.22, 0), (0, 1.5), (0, -1.5), (0, 0)


@pytest.fixture()
def room(room_yaml):
    def make(max_steps: int = 400, **kw):
        path = room_yaml(resolution=0.02, region=0.02, max_steps=max_steps, min_goal_distance=1.0)
        return DecoNavEnv(path, **kw)

    return make


def wall_clearance(x: float, y: float) -> float:
    """Distance from (x, y) to the inner faces of the room's walls at +-2 m."""
    return min(2.0 - x, x + 2.0, 2.0 - y, y + 2.0)


def hand_potentials(cfg: RewardConfig, pose, goal):
    dx, dy = goal[0] - pose[0], goal[1] - pose[1]
    d = math.hypot(dx, dy)
    g = (math.atan2(dy, dx) - pose[2] + math.pi) % (2 * math.pi) - math.pi
    delta_g = math.pi / 4 if abs(g) <= math.pi / 4 else abs(g)
    return (
        -cfg.c_progress * d,
        -cfg.c_heading * delta_g,
        cfg.c_clearance * min(wall_clearance(*pose[:2]), 1.0),
    )


def test_action_table_matches_design(room):
    env = room()
    table = env.core.action_table
    assert table.shape == (15, 2)
    assert tuple(table[FORWARD]) == (0.22, 0.0)
    assert tuple(table[LEFT]) == (0.0, 1.5)
    assert tuple(table[STOP]) == (0.0, 0.0)


def test_scripted_episode_terms_match_hand_computation(room):
    env = room()
    cfg = env.core.config.reward
    _, info = env.reset(seed=3)
    pose, goal = info["pose"], info["goal"]
    phi = hand_potentials(cfg, pose, goal)
    outcome = 0
    steps = 0
    while not outcome:
        heading = math.atan2(goal[1] - pose[1], goal[0] - pose[0]) - pose[2]
        heading = (heading + math.pi) % (2 * math.pi) - math.pi
        action = FORWARD if abs(heading) < 0.2 else (LEFT if heading > 0 else RIGHT)
        _, reward, terminated, truncated, info = env.step(action)
        steps += 1
        pose = info["pose"]
        outcome = info["outcome"]
        zero = terminated and cfg.terminal_potential_zero
        nxt = (0.0, 0.0, 0.0) if zero else hand_potentials(cfg, pose, goal)
        expect = [cfg.gamma * n - p for n, p in zip(nxt, phi, strict=True)]
        assert info["reward_progress"] == pytest.approx(expect[0], abs=1e-6)
        assert info["reward_heading"] == pytest.approx(expect[1], abs=1e-6)
        # Clearance comes from the grid's distance field: within a cell of the analytic walls.
        assert info["reward_clearance"] == pytest.approx(expect[2], abs=0.02 * cfg.c_clearance)
        base = 60.0 if outcome == 1 else (-30.0 if outcome == 2 else -0.15)
        assert info["reward_base"] == base
        total = base + info["reward_progress"] + info["reward_heading"] + info["reward_clearance"]
        assert reward == pytest.approx(total)
        # Driving straight at the goal is rewarded by the progress term (the sign fix).
        if action == FORWARD and not terminated:
            assert info["reward_progress"] > 0
        phi = nxt
        assert not truncated
    assert outcome == 1 and terminated
    assert steps < 55  # one turn of at most pi (11 steps), then 1.75 m at 0.044 m per step


def test_moving_away_is_penalised_and_turning_toward_rewarded(room):
    env = room(reward={"c_clearance": 0.0})
    env.reset(seed=0)
    sim = env.core.sim
    # Point the robot away from the goal, then drive: progress must be negative.
    sim.pose[0, 2] = math.pi
    env.core.phi[0] = np.stack(env.core._potentials(slice(0, 1)))[0]
    _, _, _, _, info = env.step(FORWARD)
    assert info["reward_progress"] < 0
    # Turning back toward the goal lowers |heading error|: the heading term is positive.
    _, _, _, _, info = env.step(LEFT)
    assert info["reward_heading"] > 0


def crash_into_north_wall(env):
    """Face the north wall (2 m away) and drive into it; the last step's reward and info."""
    env.reset(seed=1)
    env.core.sim.pose[0, 2] = math.pi / 2
    env.core.phi[0] = env.core._potentials(slice(0, 1))[0]
    for _ in range(200):
        _, reward, terminated, _, info = env.step(FORWARD)
        if terminated:
            break
    return reward, info


def test_collision_penalty_and_terminal_potential(room):
    _, info = crash_into_north_wall(room(reward={"terminal_potential_zero": True}))
    assert info["outcome"] == 2
    assert info["reward_base"] == -30.0
    # Phi(terminal) = 0, so the progress term is +c_r * d(s) of the last state.
    assert info["reward_progress"] == pytest.approx(10.0 * info["goal_distance"], rel=0.05)


def test_default_collision_pays_no_potential_bonus(room):
    """By default the potential is kept at terminal states: the last step pays only the progress
    of that step, so crashing is never a way to cash in the remaining distance."""
    reward, info = crash_into_north_wall(room())
    assert info["outcome"] == 2
    assert abs(info["reward_progress"]) <= 10.0 * 0.22 * 0.2 + 1e-9  # one step's worth at most
    assert reward == pytest.approx(-30.0 + info["reward_progress"] + info["reward_heading"]
                                   + info["reward_clearance"])  # fmt: skip


def test_truncation_is_not_terminal_and_has_no_bonus(room):
    env = room(max_steps=5)
    env.reset(seed=0)
    for k in range(5):
        _, _, terminated, truncated, info = env.step(STOP)
        assert not terminated
        assert truncated == (k == 4)
    assert info["outcome"] == 3
    assert info["reward_base"] == -0.15


def test_base_reward_only_when_shaping_off(room):
    env = room(reward="base")
    env.reset(seed=0)
    _, reward, *_, info = env.step(FORWARD)
    assert reward == -0.15
    assert info["reward_progress"] == info["reward_heading"] == info["reward_clearance"] == 0.0


def test_presets():
    assert reward_config("default").goal_reward == 60.0
    eq10 = reward_config("eq10")
    assert (eq10.goal_reward, eq10.collision_penalty, eq10.step_penalty) == (40.0, -20.0, -0.15)
    assert reward_config({"preset": "eq10", "c_progress": 2.0}).c_progress == 2.0
    with pytest.raises(ConfigError, match="reward.c_progres"):
        reward_config({"c_progres": 1.0})
    with pytest.raises(ConfigError, match="reward.preset"):
        reward_config("nope")
    with pytest.raises(ConfigError, match="reward.shaping"):
        reward_config({"shaping": 1.0})
