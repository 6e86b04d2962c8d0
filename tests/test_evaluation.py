"""Evaluation protocol: interval estimates, per-episode metrics, and identical suites."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from deconav.envs.nav_env import DecoNavEnv
from deconav.errors import DecoNavError
from deconav.evaluation.evaluate import evaluate
from deconav.evaluation.rollout import run_episode
from deconav.evaluation.stats import bootstrap_mean_ci, wilson_interval


@pytest.mark.parametrize(
    ("k", "n", "lo", "hi"),
    [  # reference values: statsmodels.stats.proportion.proportion_confint(k, n, method="wilson")
        (8, 10, 0.4901625, 0.9433178),
        (0, 10, 0.0, 0.2775328),
        (10, 10, 0.7224672, 1.0),
    ],
)
def test_wilson_interval_known_values(k, n, lo, hi):
    assert wilson_interval(k, n) == pytest.approx((lo, hi), abs=1e-6)


@pytest.mark.parametrize(("k", "n"), [(47, 50), (500, 1000), (1, 200), (199, 200)])
def test_wilson_interval_is_the_score_test_inversion(k, n):
    """By definition the Wilson bounds are the p where the score statistic equals z:
    (k/n - p)^2 = z^2 p (1 - p) / n; solved here by root finding, independently of the
    closed form."""
    from scipy.optimize import brentq

    z, phat = stats.norm.ppf(0.975), k / n

    def score(p):
        return (phat - p) ** 2 - z * z * p * (1 - p) / n

    lo, hi = brentq(score, 1e-12, phat), brentq(score, phat, 1 - 1e-12)
    assert wilson_interval(k, n) == pytest.approx((lo, hi), abs=1e-7)  # z to 7 digits


def test_bootstrap_interval_agrees_with_scipy_and_with_theory():
    rng = np.random.default_rng(3)
    x = rng.normal(2.0, 1.0, 400)
    ours = bootstrap_mean_ci(x, resamples=4000)
    ref = stats.bootstrap((x,), np.mean, n_resamples=4000, method="percentile", random_state=1)
    assert ours == pytest.approx(tuple(ref.confidence_interval), abs=0.01)
    half = 1.959964 * x.std(ddof=1) / math.sqrt(len(x))  # normal theory for the mean
    assert ours == pytest.approx((x.mean() - half, x.mean() + half), abs=0.015)
    assert bootstrap_mean_ci(np.full(5, 1.5)) == (1.5, 1.5)
    assert all(math.isnan(v) for v in bootstrap_mean_ci(np.array([])))


class TurnThenDrive:
    """Turns on the spot (at 1 rad/s) until facing the goal, then drives straight at full speed."""

    name = "scripted"

    def __init__(self, v_max: float, w_max: float):
        self.v_max, self.w_max = v_max, w_max
        self.commands: list[tuple[float, float]] = []

    def reset(self, info):
        self.commands = []

    def act(self, obs, info):
        x, y, th = info["pose"]
        gx, gy = info["goal"]
        err = (math.atan2(gy - y, gx - x) - th + math.pi) % (2 * math.pi) - math.pi
        v, w = (0.0, math.copysign(1.0, err)) if abs(err) > 0.1 else (self.v_max, 0.0)
        self.commands.append((v, w))
        return np.array([2 * v / self.v_max - 1.0, w / self.w_max], dtype=np.float32)


def test_metrics_of_a_scripted_trajectory(room_yaml):
    env = DecoNavEnv(room_yaml(resolution=0.025, region=0.05), action_type="continuous")
    robot = env.core.world.robot
    ctrl = TurnThenDrive(robot.v_max, robot.w_max)
    r = run_episode(env, ctrl, seed=5)
    dt, tol = env.core.world.episode.dt, env.core.world.episode.goal_tolerance
    assert r.outcome == "success"
    forward = sum(1 for v, _ in ctrl.commands if v > 0)
    assert r.steps == len(ctrl.commands)
    assert r.path_length == pytest.approx(forward * robot.v_max * dt, abs=1e-9)
    # It drove straight at the goal: the path is the start-goal distance less the tolerance,
    # up to the last step's overshoot of the tolerance circle and the 0.1 rad heading slack.
    d = math.dist(r.start[:2], r.goal)
    assert d - tol - 1e-9 <= r.path_length < d - tol + robot.v_max * dt + 0.01
    w = np.array([0.0] + [c[1] for c in ctrl.commands])
    assert r.smoothness == pytest.approx(np.abs(np.diff(w)).sum() / r.steps)
    assert r.min_clearance == pytest.approx(2.0 - 1.05 - 0.0, abs=0.1)  # nearest wall ~0.95 m


def test_worker_processes_give_the_same_episodes_and_shield_counts():
    """Splitting a one-by-one suite between processes changes the wall time, nothing else."""
    from deconav.cli import main

    def same(a, b):
        for name in ("seeds", "outcome", "steps", "episode_return", "path_length", "start"):
            np.testing.assert_array_equal(getattr(a.episodes, name), getattr(b.episodes, name))
        assert a.summary() | {"wall_time_s": 0} == b.summary() | {"wall_time_s": 0}

    same(evaluate("env1-dynamic", "astar", episodes=9, seed=40),
         evaluate("env1-dynamic", "astar", episodes=9, seed=40, workers=2))  # fmt: skip
    model = "models/env1-dynamic/ppo-sca"
    alone = evaluate("env1-dynamic", model, episodes=4, seed=3, shield={})  # vetoes in 3 of 4
    split = evaluate("env1-dynamic", model, episodes=4, seed=3, shield={}, workers=2)
    same(alone, split)
    assert split.summary()["shield_override_rate"] > 0
    assert main(["eval", "env1-static", "astar", "--episodes", "2", "--workers", "0"]) == 2
    with pytest.raises(DecoNavError, match="workers 0"):  # batched policies check it too
        evaluate("env1-static", "models/env1-static/ppo-s", episodes=1, workers=0)


def test_the_same_suite_gives_the_same_episodes_to_every_controller(tmp_path):
    """Batched policies and one-by-one planners face identical starts, goals and obstacles."""
    from deconav.agents.config import train_config
    from deconav.agents.ppo import train

    run = tmp_path / "run"
    cfg = train_config("ppo-s", None, {"total_steps": 512, "num_envs": 4, "n_steps": 64,
                                       "eval_every": 0, "tensorboard": False})  # fmt: skip
    train("env1-dynamic", cfg, run, progress=False)
    results = [evaluate("env1-dynamic", c, episodes=6, seed=40)
               for c in ("astar", "goal-seeker", str(run))]  # fmt: skip
    for other in results[1:]:
        np.testing.assert_array_equal(other.episodes.seeds, results[0].episodes.seeds)
        np.testing.assert_allclose(other.episodes.start, results[0].episodes.start)
        np.testing.assert_allclose(other.episodes.goal, results[0].episodes.goal)
        np.testing.assert_allclose(other.optimal_length, results[0].optimal_length)
    again = evaluate("env1-dynamic", "astar", episodes=6, seed=40)
    assert again.summary() | {"wall_time_s": 0} == results[0].summary() | {"wall_time_s": 0}
