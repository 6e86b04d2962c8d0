"""Evaluate any controller on a fixed, seeded episode suite of a scenario.

Episode ``k`` of the suite with seed ``S`` is the episode seeded ``S + k``: the same start, goal,
obstacle motions and sensor noise for every controller. Learned policies run batched (one env per
episode); per-episode controllers (scripted, planners) step a single env.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from deconav.agents.files import is_model
from deconav.envs.core import COLLISION, SUCCESS, TIMEOUT, NavCore
from deconav.envs.episodes import EpisodeBatch, optimal_lengths, path_ratio, run_seeded_episodes
from deconav.envs.nav_env import DecoNavEnv
from deconav.envs.scenario import load_scenario
from deconav.envs.sites import episode_scenario
from deconav.errors import DecoNavError
from deconav.evaluation.rollout import (
    OUTCOME_CODES,
    check_controller,
    controller_env_options,
    load_checked_policy,
    make_controller,
    run_episode,
)
from deconav.evaluation.stats import bootstrap_mean_ci, wilson_interval
from deconav.workers import process_pool


@dataclass
class Evaluation:
    """A controller's results on a suite: per-episode arrays and the summary."""

    scenario: str
    controller: str
    seed: int
    episodes: EpisodeBatch
    wall_time: float
    optimal_length: np.ndarray | None = None
    """L*: the geodesic shortest drivable path from each start to its goal (metres)."""
    dt: float = 0.2
    """The scenario's control period (s), for times."""
    extra: dict[str, Any] | None = None
    """Controller-specific numbers for the summary (a shield's override rate)."""

    def path_ratio(self) -> np.ndarray:
        """(L - L*) / L* of the successful episodes (Fig. 11-12's path-difference ratio)."""
        if self.optimal_length is None:
            return np.zeros(0)
        return path_ratio(self.episodes, self.optimal_length)

    def summary(self) -> dict[str, Any]:
        """Rates with Wilson 95 % intervals, means with bootstrap 95 % intervals."""
        ep = self.episodes
        n = len(ep.outcome)
        ok = ep.outcome == SUCCESS
        succ = int(ok.sum())
        path_ok = ep.path_length[ok]
        return {
            "scenario": self.scenario,
            "controller": self.controller,
            "episodes": n,
            "seed": self.seed,
            "success_rate": succ / n if n else 0.0,
            "success_ci95": list(wilson_interval(succ, n)),
            "collision_rate": ep.rate(COLLISION),
            "timeout_rate": ep.rate(TIMEOUT),
            "path_length_mean": _mean(path_ok),
            "path_length_ci95": list(bootstrap_mean_ci(path_ok)),
            "path_ratio_mean": _mean(self.path_ratio()),
            "path_ratio_ci95": list(bootstrap_mean_ci(self.path_ratio())),
            "steps_mean": _mean(ep.steps[ok]),
            "time_to_goal_mean": _mean(ep.steps[ok] * self.dt),
            "smoothness_mean": _mean(ep.smoothness) if ep.smoothness is not None else None,
            "min_clearance_mean": _mean(ep.min_clearance),
            "wall_time_s": self.wall_time,
            **(self.extra or {}),
        }


def _mean(x: np.ndarray) -> float | None:
    return float(np.mean(x)) if len(x) else None


def evaluate(
    scenario: str,
    controller: str,
    episodes: int = 1000,
    seed: int = 0,
    max_batch: int = 256,
    shield: dict[str, Any] | None = None,
    workers: int = 1,
) -> Evaluation:
    """Run ``controller`` (a run directory, model file or controller name) on the suite.

    Args:
        scenario: scenario name or YAML path.
        controller: a run directory or model file (a learned policy), or a controller name.
        episodes: episodes in the suite.
        seed: the suite's first seed.
        max_batch: most episodes a learned policy runs at once.
        shield: options (possibly empty) of a safety shield around a learned policy
            (:class:`~deconav.planners.shield.ShieldedController`); it then steps one env at a
            time. None: no shield.
        workers: processes for controllers that step one env at a time (planners, shielded
            policies); the episodes are split between them and the results are the same.
            Batched policies run in this process whatever it is.
    """
    if workers < 1:
        raise DecoNavError(f"workers {workers}: must be at least 1")
    if episodes < 1:
        raise DecoNavError(f"episodes {episodes}: must be at least 1")
    check_controller(controller)
    seeds = range(seed, seed + episodes)
    t0 = time.perf_counter()
    extra = None
    if shield is not None or not is_model(controller):
        batch, overrides, steps = _run_one_by_one(scenario, controller, seeds, shield, workers)
        if shield is not None:
            extra = {"shield_override_rate": overrides / max(steps, 1)}
            controller = f"{controller} (shielded)"
    else:
        policy = load_checked_policy(controller)
        opts = policy.env_options()
        first = episode_scenario(load_scenario(scenario), seed)  # a site: its first layout
        policy.check_env(NavCore(first, 1, seed=0, **opts).obs_dim, scenario)
        batch = run_seeded_episodes(scenario, policy.act_batch, seeds, max_batch, **opts)
    sc = load_scenario(scenario)  # once, for L* and the control period
    lstar = optimal_lengths(sc, batch)
    dt = sc.world.episode.dt
    wall = time.perf_counter() - t0
    return Evaluation(scenario, controller, seed, batch, wall, lstar, dt, extra)


def _run_one_by_one(
    scenario: str,
    controller: str,
    seeds: range,
    shield: dict[str, Any] | None = None,
    workers: int = 1,
) -> tuple[EpisodeBatch, int, int]:
    """The suite one episode at a time, in ``workers`` processes if more than one. Returns the
    episodes and the shield's overrides and steps (zeros without a shield)."""
    if workers == 1 or len(seeds) < 2:
        parts = [_run_seeds(seeds, _start_controller(scenario, controller, shield))]
    else:
        # A few chunks per worker, so that one slow chunk does not leave the others idle; map
        # keeps them in seed order.
        size = max(1, math.ceil(len(seeds) / (4 * workers)))
        chunks = [seeds[i : i + size] for i in range(0, len(seeds), size)]
        with process_pool(workers, _start_worker, (scenario, controller, shield)) as pool:
            parts = list(pool.map(_run_seeds, chunks))
    rows = [row for part in parts for row in part[0]]
    cols = list(zip(*rows, strict=True)) if rows else [[]] * 8
    batch = EpisodeBatch(
        np.asarray(list(seeds)),
        np.asarray(cols[0], dtype=np.int64),
        np.asarray(cols[1], dtype=np.int64),
        np.asarray(cols[2], dtype=float),
        np.asarray(cols[3], dtype=float),
        np.asarray(cols[4], dtype=float),
        np.asarray(cols[5], dtype=float).reshape(-1, 3),
        np.asarray(cols[6], dtype=float).reshape(-1, 2),
        np.asarray(cols[7], dtype=float),
    )
    return batch, sum(p[1] for p in parts), sum(p[2] for p in parts)


def _start_controller(
    scenario: str, controller: str, shield: dict[str, Any] | None
) -> tuple[DecoNavEnv, Any, Any]:
    """The env, its controller and, on a site scenario (a layout per episode), how to build
    the controller anew for each episode's layout (else None)."""
    env = DecoNavEnv(scenario, **controller_env_options(controller))
    remake = None
    if env.scenario.site is not None:
        remake = functools.partial(make_controller, controller, shield=shield)
    return env, make_controller(controller, env, shield), remake


_WORKER: tuple[DecoNavEnv, Any, Any] | None = None
"""A worker process's env, controller and controller factory, for :func:`_run_seeds`."""


def _start_worker(scenario: str, controller: str, shield: dict[str, Any] | None) -> None:
    global _WORKER
    _WORKER = _start_controller(scenario, controller, shield)


def _run_seeds(
    seeds: range, started: tuple[DecoNavEnv, Any, Any] | None = None
) -> tuple[list[tuple], int, int]:
    """Episodes ``seeds`` with ``started`` (env, controller), by default the worker's: rows of
    results, and how many of its steps the shield overrode and took (controllers are
    deterministic and reset per episode, so which process runs an episode does not change it)."""
    env, ctrl, remake = started or _WORKER
    overrides = steps = 0
    rows = []
    for s in seeds:
        if remake is not None:  # a site scenario: this episode's layout, a controller on it
            env.load_layout(s)
            ctrl = remake(env)
        before = getattr(ctrl, "overrides", 0), getattr(ctrl, "steps", 0)
        r = run_episode(env, ctrl, seed=s)
        overrides += getattr(ctrl, "overrides", 0) - before[0]
        steps += getattr(ctrl, "steps", 0) - before[1]
        rows.append((OUTCOME_CODES[r.outcome], r.steps, r.episode_return, r.path_length,
                     r.min_clearance, r.start, r.goal, r.smoothness))  # fmt: skip
    return rows, overrides, steps


def format_summary(s: dict[str, Any]) -> str:
    """A few human-readable lines."""
    lo, hi = s["success_ci95"]
    lines = [
        f"{s['controller']} on {s['scenario']}: {s['episodes']} episodes (suite seed {s['seed']})",
        f"  success   {s['success_rate']:6.1%}  (95% CI {lo:.1%} - {hi:.1%})",
        f"  collision {s['collision_rate']:6.1%}",
        f"  timeout   {s['timeout_rate']:6.1%}",
    ]
    if s["path_length_mean"] is not None and not math.isnan(s["path_length_mean"]):
        lines.append(f"  path length of successes {s['path_length_mean']:.2f} m")
    if s["path_ratio_mean"] is not None:
        lines.append(f"  path-difference ratio (L - L*) / L* {100 * s['path_ratio_mean']:.1f} %")
    if s.get("time_to_goal_mean") is not None:
        lines.append(f"  time to goal {s['time_to_goal_mean']:.1f} s")
    if s.get("smoothness_mean") is not None:
        lines.append(f"  smoothness: mean |change of w| {s['smoothness_mean']:.3f} rad/s per step")
    lines.append(f"  wall time {s['wall_time_s']:.2f} s")
    return "\n".join(lines)
