"""``deconav bench train``: our PPO beside Stable-Baselines3's PPO, end to end, in the same run.

Both learners get the same batched simulator (SB3 through :class:`SB3VecEnv`), the same scenario
and reward, the same networks (separate 128-128 tanh actor and critic), the same ``num_envs``,
``n_steps``, epochs, minibatch size, learning rate schedule, clipping, coefficients and reward
scale, and one torch thread each; SB3 on its DummyVecEnv is also run with two torch threads (its
default on 2 cores) and the faster of the two is the one compared. Two measurements:

- throughput: env-steps/s of a fixed amount of training (target-KL early stopping off, so both do
  every epoch), median of ``repeats``; ours as configured (``update_threads = 2``: the critic's
  half of each minibatch step on the second core, bitwise the same training) and on one core;
- sample efficiency: greedy success on the same 100 held-out seeded episodes every
  ``eval_every`` steps, over several seeds (learning curves).
"""

from __future__ import annotations

import dataclasses
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Any

import numpy as np
import torch

from deconav.agents.config import PPOConfig, train_config
from deconav.agents.cpu import configure_small_networks
from deconav.agents.ppo import train
from deconav.agents.run import training_seeds
from deconav.bench.sim import cpu_model
from deconav.envs.core import SUCCESS
from deconav.envs.episodes import run_seeded_episodes
from deconav.envs.vector_env import DecoNavVectorEnv


def _config(steps: int, seed: int, **changes: Any) -> PPOConfig:
    cfg = train_config(
        "ppo-s", overrides={"total_steps": steps, "seed": seed, "tensorboard": False}
    )
    return dataclasses.replace(cfg, **changes)


#: A configuration for throughput: many environments, short rollouts, few epochs.
THROUGHPUT = {"num_envs": 256, "n_steps": 32, "update_epochs": 4, "num_minibatches": 4}
#: The configurations measured, as changes to PPO-S's defaults.
CONFIGURATIONS = {"default": {}, "throughput": THROUGHPUT}


def ours_rate(scenario: str, steps: int, seed: int = 0, **changes: Any) -> float:
    """Steps/s from the first rollout to the end of the last update (as SB3's ``learn``)."""
    import csv

    cfg = _config(steps, seed, target_kl=None, eval_every=0, checkpoint_every=10**12, **changes)
    with tempfile.TemporaryDirectory() as out:
        train(scenario, cfg, out, progress=False)
        with open(f"{out}/metrics.csv") as f:
            return float(list(csv.DictReader(f))[-1]["steps_per_second"])


def _sb3_model(scenario: str, cfg: PPOConfig, vec: str = "batched"):
    """SB3 PPO on our batched env (``batched``) or, as an SB3 user would set it up, on a
    ``DummyVecEnv`` of single Gymnasium envs (``dummy``)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.logger import Logger
    from torch import nn

    from deconav.agents.sb3_vec_env import SB3VecEnv
    from deconav.envs.nav_env import DecoNavEnv

    if vec == "batched":
        venv = DecoNavVectorEnv(scenario, cfg.num_envs, **cfg.env.kwargs())
        venv.core.sim.seed(training_seeds(cfg.seed, cfg.num_envs))
        env = SB3VecEnv(venv, reward_scale=cfg.reward_scale)
    else:
        env = make_vec_env(
            DecoNavEnv, cfg.num_envs, seed=cfg.seed,
            env_kwargs={"scenario": scenario, **cfg.env.kwargs()},
        )  # fmt: skip
        env = _scaled_reward(env, cfg.reward_scale)  # the same fixed scale as ours
    lr = cfg.lr
    model = PPO(
        "MlpPolicy",
        env,
        learning_rate=(lambda f: f * lr) if cfg.anneal_lr else lr,
        n_steps=cfg.n_steps,
        batch_size=cfg.minibatch_size,
        n_epochs=cfg.update_epochs,
        gamma=cfg.gamma,
        gae_lambda=cfg.gae_lambda,
        clip_range=cfg.clip_coef,
        ent_coef=cfg.ent_coef,
        vf_coef=cfg.vf_coef,
        max_grad_norm=cfg.max_grad_norm,
        target_kl=cfg.target_kl,
        policy_kwargs={
            "net_arch": {"pi": list(cfg.hidden_sizes), "vf": list(cfg.hidden_sizes)},
            "activation_fn": nn.Tanh,
        },
        seed=cfg.seed,
        device="cpu",
        verbose=0,
    )
    # What SB3 sets up itself at verbose=0 (records, writes nothing), minus the empty
    # /tmp/SB3-<date> directory it would make on every learn().
    model.set_logger(Logger(folder=None, output_formats=[]))
    return model


def _scaled_reward(venv, scale: float):
    """``venv`` with rewards times ``scale`` (the class is made here: SB3 is an optional extra)."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class ScaledReward(VecEnvWrapper):
        def reset(self):
            return self.venv.reset()

        def step_wait(self):
            obs, reward, done, infos = self.venv.step_wait()
            return obs, reward * scale, done, infos

    return ScaledReward(venv)


def sb3_rate(
    scenario: str,
    steps: int,
    seed: int = 0,
    vec: str = "batched",
    torch_threads: int = 1,
    **changes: Any,
) -> float:
    """Steps/s of SB3's ``learn``, with ``torch_threads`` torch threads (restored to one)."""
    configure_small_networks()
    cfg = _config(steps, seed, target_kl=None, **changes)
    model = _sb3_model(scenario, cfg, vec)
    torch.set_num_threads(torch_threads)
    try:
        t0 = time.perf_counter()
        model.learn(total_timesteps=steps)
        return model.num_timesteps / (time.perf_counter() - t0)
    finally:
        torch.set_num_threads(1)


def _greedy_success(act, scenario: str, cfg: PPOConfig, seeds) -> float:
    ev = run_seeded_episodes(scenario, act, seeds, **cfg.env.kwargs())
    return ev.rate(SUCCESS)


def ours_curve(
    scenario: str, steps: int, seed: int, eval_every: int, **changes: Any
) -> list[tuple[int, float]]:
    import csv

    cfg = _config(steps, seed, eval_every=eval_every, checkpoint_every=10**12, **changes)
    with tempfile.TemporaryDirectory() as out:
        train(scenario, cfg, out, progress=False)
        with open(f"{out}/metrics.csv") as f:
            return [
                (int(r["global_step"]), float(r["eval_success_rate"]))
                for r in csv.DictReader(f)
                if r["eval_success_rate"]
            ]


def sb3_curve(
    scenario: str, steps: int, seed: int, eval_every: int, **changes: Any
) -> list[tuple[int, float]]:
    from stable_baselines3.common.callbacks import BaseCallback

    configure_small_networks()
    cfg = _config(steps, seed, **changes)
    model = _sb3_model(scenario, cfg)
    seeds = range(cfg.eval_seed, cfg.eval_seed + cfg.eval_episodes)
    curve: list[tuple[int, float]] = []

    def act(obs: np.ndarray) -> np.ndarray:
        return model.predict(obs, deterministic=True)[0]

    class Every(BaseCallback):
        last = 0

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            if self.num_timesteps - self.last >= eval_every:
                self.last = self.num_timesteps
                curve.append((self.num_timesteps, _greedy_success(act, scenario, cfg, seeds)))

    model.learn(total_timesteps=steps, callback=Every())
    if not curve or curve[-1][0] != model.num_timesteps:
        curve.append((model.num_timesteps, _greedy_success(act, scenario, cfg, seeds)))
    return curve


def run_train_bench(quick: bool = False, peer: bool = True) -> dict[str, Any]:
    scenario = "env1-static"
    rate_steps = 40_960 if quick else 163_840
    repeats = 1 if quick else 3
    curve_steps = 131_072 if quick else 409_600
    seeds = [0] if quick else [0, 1, 2]
    eval_every = 40_960
    res: dict[str, Any] = {
        "machine": {"cpu": cpu_model(), "cores": os.cpu_count()},
        "date": time.strftime("%Y-%m-%d"),
        "scenario": scenario,
        "config": {
            k: v
            for k, v in _config(rate_steps, 0).to_dict().items()
            if k in ("num_envs", "n_steps", "update_epochs", "num_minibatches", "hidden_sizes")
        },
    }
    for key, changes in CONFIGURATIONS.items():
        ours, ours1, theirs, dummy, dummy2 = [], [], [], [], []
        for _ in range(repeats):  # interleaved, so all see the same machine load
            ours.append(ours_rate(scenario, rate_steps, **changes))
            ours1.append(ours_rate(scenario, rate_steps, update_threads=1, **changes))
            if peer:
                theirs.append(sb3_rate(scenario, rate_steps, vec="batched", **changes))
                dummy.append(sb3_rate(scenario, rate_steps, vec="dummy", **changes))
                # SB3 with torch's second thread (as it runs by default on 2 cores).
                dummy2.append(
                    sb3_rate(scenario, rate_steps, vec="dummy", torch_threads=2, **changes)
                )
        rates: dict[str, Any] = {
            "changes": changes,
            "ours": statistics.median(ours),
            "ours_one_core": statistics.median(ours1),
        }
        if peer:
            # The peer at its better thread count.
            one, two = statistics.median(dummy), statistics.median(dummy2)
            rates["sb3_dummy_vec_env_1_thread"] = one
            rates["sb3_dummy_vec_env_2_threads"] = two
            rates["sb3_dummy_vec_env"] = max(one, two)
            rates["sb3_on_our_batched_env"] = statistics.median(theirs)
            for peer_key in ("sb3_dummy_vec_env", "sb3_on_our_batched_env"):
                rates[f"ratio_vs_{peer_key}"] = rates["ours"] / rates[peer_key]
                rates[f"ratio_one_core_vs_{peer_key}"] = rates["ours_one_core"] / rates[peer_key]
        res.setdefault("rates", {})[key] = rates
    # Learning curves at both configurations: the throughput one must learn as well per sample.
    for key, changes in CONFIGURATIONS.items():
        curves: dict[str, Any] = {"ours": {}, "sb3": {}}
        for s in seeds:
            curves["ours"][s] = ours_curve(scenario, curve_steps, s, eval_every, **changes)
            if peer:
                curves["sb3"][s] = sb3_curve(scenario, curve_steps, s, eval_every, **changes)
        res.setdefault("curves", {})[key] = curves
    return res


#: The SB3 flow's settings: name -> (environment changes, code run before anything is imported).
SB3_FLOW_SETTINGS = {
    "defaults": ({}, ""),
    "numba_one_thread": ({"NUMBA_NUM_THREADS": "1"}, ""),
    # numba's pool started before deconav's import, so as it ran before deconav's defaults.
    "pool_as_before": ({}, "import numba; numba.get_num_threads()"),
}

_SB3_FLOW = """
{before}
import json, time
import gymnasium as gym
from stable_baselines3 import PPO
import deconav.envs  # registers deconav/<scenario>-v0
from deconav.agents.sb3_vec_env import SB3VecEnv
venv = gym.make_vec("deconav/{scenario}-v0", num_envs={num_envs},
                    vectorization_mode="vector_entry_point")
model = PPO("MlpPolicy", SB3VecEnv(venv, seed=0), n_steps={n_steps}, batch_size={batch},
            n_epochs={epochs}, seed=0, device="cpu", verbose=0)
model.learn(total_timesteps={warmup})
t0 = time.perf_counter()
model.learn(total_timesteps={steps}, reset_num_timesteps=False)
print(json.dumps({{"rate": {steps} / (time.perf_counter() - t0)}}))
"""


def sb3_flow_rate(
    setting: str,
    scenario: str = "env2-dynamic",
    steps: int = 16_384,
    num_envs: int = 256,
    n_steps: int = 32,
    settings: dict[str, tuple[dict[str, str], str]] | None = None,
) -> float:
    """Env-steps/s of an SB3 user's PPO on deconav's native vector env, in a fresh process.

    The flow as a user writes it: ``gym.make_vec(..., vectorization_mode="vector_entry_point")``
    behind :class:`~deconav.agents.sb3_vec_env.SB3VecEnv`, SB3's ``MlpPolicy`` and torch at
    their defaults (torch takes every core), ``num_envs`` x ``n_steps`` per rollout, 4 epochs of
    minibatches of 2048; one rollout and update of warm-up, then ``steps`` timed.

    Args:
        setting: a key of ``settings`` (numba's pool for the process).
        scenario, steps, num_envs, n_steps: what is trained and for how long.
        settings: name -> (environment changes, code run before anything is imported);
            :data:`SB3_FLOW_SETTINGS` if None.
    """
    from deconav.sim.threads import POOL_VARS

    changes, before = (SB3_FLOW_SETTINGS if settings is None else settings)[setting]
    # As a user who set none of the pool's variables, but for the setting's own.
    env = {k: v for k, v in os.environ.items() if k not in POOL_VARS}
    env.update(changes)
    code = _SB3_FLOW.format(
        before=before, scenario=scenario, num_envs=num_envs, n_steps=n_steps,
        batch=min(2048, num_envs * n_steps), epochs=4, warmup=num_envs * n_steps, steps=steps,
    )  # fmt: skip
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, check=True, capture_output=True, text=True
    )
    return float(json.loads(out.stdout.strip().splitlines()[-1])["rate"])


def run_busy_train_bench(quick: bool = False, peer: bool = True) -> dict[str, Any]:
    """Training quiet and beside one CPU-bound process that the benchmark starts and stops.

    - ``ours``: our PPO as configured (the throughput configuration, env1-static) and with
      ``update_threads = 1``, in this process;
    - ``sb3_flow``: :func:`sb3_flow_rate` on env2-dynamic, N = 256, with deconav's defaults,
      with ``NUMBA_NUM_THREADS=1`` and with the pool as it ran before the defaults (only with
      ``peer``: SB3 is an optional extra).

    Every setting is alternated with the others within a round (medians over rounds; the
    ratios are taken within a round, so they hold while other work on the machine varies).
    """
    from deconav.bench.busy import alternate

    repeats = 1 if quick else 3
    ours_steps = 16_384 if quick else 40_960
    flow_steps = 8_192 if quick else 16_384
    ours = {
        "ours": lambda: ours_rate("env1-static", ours_steps, **THROUGHPUT),
        "ours_update_threads_1": lambda: ours_rate(
            "env1-static", ours_steps, update_threads=1, **THROUGHPUT
        ),
    }
    res: dict[str, Any] = {"ours": alternate(lambda name, busy: ours[name](), list(ours), repeats)}
    if peer:
        res["sb3_flow"] = sb3_flow_busy(flow_steps, repeats)
    return res


def sb3_flow_busy(
    steps: int = 16_384,
    repeats: int = 3,
    settings: dict[str, tuple[dict[str, str], str]] | None = None,
) -> dict[str, Any]:
    """:func:`sb3_flow_rate` for every one of ``settings`` (:data:`SB3_FLOW_SETTINGS` if None;
    they must include ``defaults`` and ``numba_one_thread``), quiet and beside one busy
    process, alternated; with the defaults' median ratio to ``NUMBA_NUM_THREADS=1`` per
    condition (taken within each round)."""
    from deconav.bench.busy import alternate

    table = SB3_FLOW_SETTINGS if settings is None else settings
    flow = alternate(
        lambda name, busy: sb3_flow_rate(name, steps=steps, settings=table), list(table), repeats
    )
    for cond in ("quiet", "busy"):
        pairs = zip(
            flow["defaults"][f"{cond}_runs"], flow["numba_one_thread"][f"{cond}_runs"], strict=True
        )
        flow[f"{cond}_defaults_vs_one_thread"] = statistics.median(a / b for a, b in pairs)
    return flow


def _format_busy(busy: dict[str, Any]) -> list[str]:
    lines = [
        "quiet and beside one busy process (started and stopped by the benchmark), alternated "
        "in one run (env-steps/s, medians):"
    ]
    for name, r in busy["ours"].items():
        lines.append(f"  {name:<24} quiet {r['quiet']:>9,.0f}   busy {r['busy']:>9,.0f}")
    flow = busy.get("sb3_flow")
    if flow is None:
        return lines
    lines.append("  SB3 PPO on gym.make_vec(env2-dynamic, N=256, vector_entry_point):")
    for name in SB3_FLOW_SETTINGS:
        r = flow[name]
        lines.append(f"    {name:<22} quiet {r['quiet']:>9,.0f}   busy {r['busy']:>9,.0f}")
    lines.append(
        f"    defaults / NUMBA_NUM_THREADS=1: quiet {flow['quiet_defaults_vs_one_thread']:.2f}, "
        f"busy {flow['busy_defaults_vs_one_thread']:.2f}"
    )
    return lines


def format_table(res: dict[str, Any]) -> str:
    lines = [
        f"deconav bench train  ({res['date']}, {res['machine']['cpu']})",
        f"scenario {res['scenario']}, ppo-s, defaults {res['config']}",
    ]
    for key, r in res["rates"].items():
        lines.append(
            f"{key} config {r['changes'] or ''}: ours {r['ours']:,.0f} env-steps/s "
            f"({r['ours_one_core']:,.0f} with update_threads 1, on one core)"
        )
        if "sb3_dummy_vec_env" in r:
            threads = (
                f"faster of {r['sb3_dummy_vec_env_1_thread']:,.0f} / "
                f"{r['sb3_dummy_vec_env_2_threads']:,.0f} with 1 / 2 torch threads"
            )
            for peer_key, what in (
                ("sb3_dummy_vec_env", f"on a DummyVecEnv of Gymnasium envs ({threads})"),
                ("sb3_on_our_batched_env", "on our batched env (same update arithmetic)"),
            ):
                lines.append(
                    f"  SB3 PPO {what}: {r[peer_key]:,.0f}; ours is "
                    f"{r[f'ratio_vs_{peer_key}']:.2f}x "
                    f"({r[f'ratio_one_core_vs_{peer_key}']:.2f}x on one core)"
                )
    for key, by_who in res["curves"].items():
        lines.append(f"{key} config, greedy success on 100 held-out episodes (step: per seed):")
        for who, curves in by_who.items():
            for seed, curve in curves.items():
                pts = "  ".join(f"{s // 1000}k:{p:.0%}" for s, p in curve)
                lines.append(f"  {who:>4} seed {seed}: {pts}")
    if "busy" in res:
        lines += _format_busy(res["busy"])
    return "\n".join(lines)


def main(as_json: bool = False, quick: bool = False, peer: bool = True, busy: bool = True) -> None:
    res = run_train_bench(quick=quick, peer=peer)
    if busy:
        res["busy"] = run_busy_train_bench(quick=quick, peer=peer)
    print(json.dumps(res, indent=2) if as_json else format_table(res))
