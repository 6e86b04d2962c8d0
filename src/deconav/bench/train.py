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
    return "\n".join(lines)


def main(as_json: bool = False, quick: bool = False, peer: bool = True) -> None:
    res = run_train_bench(quick=quick, peer=peer)
    print(json.dumps(res, indent=2) if as_json else format_table(res))
