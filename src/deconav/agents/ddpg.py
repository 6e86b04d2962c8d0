"""DDPG from Stable-Baselines3 on the continuous action space: the paper's off-policy baseline.

The learner is SB3's own ``DDPG`` (a user can rerun it with nothing of ours but the env), driven
on our batched simulator through :class:`~deconav.agents.sb3_vec_env.SB3VecEnv`, on the same task
as PPO-S: the same scenarios, observations, shaped reward (eq. 14) and reward scale, the same
128-128 hidden layers. What this module adds is the run around it, the same as a PPO run's:
``config.yaml``, ``metrics.csv`` (through :class:`~deconav.agents.run_log.RunLog`), TensorBoard,
periodic greedy evaluation on fixed seeded episodes, ``model.pt`` / ``best.pt`` in our own
weights-only format (loaded by :func:`deconav.agents.policy.load_policy` as a Controller),
a resumable ``checkpoint.pt`` and a clean stop on Ctrl-C.

One SB3 callback does the bookkeeping. Everything that writes (metrics rows, evaluation,
checkpoints, the Ctrl-C stop) happens at the start of a rollout, i.e. between one vector step's
gradient updates and the next step: a consistent point where the replay buffer, the networks and
the environments agree, so a checkpoint taken there resumes exactly (tested bit-identical).

``checkpoint.pt`` holds the actor, critic and both target networks, both Adam states, the
replay buffer (the filled part), SB3's step and update counters, every environment's state and
last observation, the exploration noise state and the NumPy / action-space random states SB3
samples from, the recent episodes and the best evaluation so far.
"""

from __future__ import annotations

import collections
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml

from deconav.agents import checkpoint as ckpt
from deconav.agents.cpu import configure_small_networks
from deconav.agents.ddpg_config import DDPGConfig, ddpg_config, from_dict
from deconav.agents.ppo import (
    TrainResult,
    env_options,
    scenario_label,
    training_seeds,
)
from deconav.agents.run_log import (
    Progress,
    RunLog,
    StopSignal,
    crossed,
    episode_row,
    eval_row,
    status_text,
)
from deconav.envs.core import COLLISION, SUCCESS, TIMEOUT
from deconav.envs.episodes import EpisodeBatch, optimal_lengths, run_seeded_episodes
from deconav.envs.scenario import Scenario, load_scenario
from deconav.envs.vector_env import DecoNavVectorEnv
from deconav.errors import DecoNavError
from deconav.sim import set_sim_threads

#: Written into DDPG files; see :mod:`deconav.agents.checkpoint`.
MODEL_FORMAT = "deconav-ddpg-model/1"
CHECKPOINT_FORMAT = "deconav-ddpg-checkpoint/1"

#: Columns of a DDPG run's ``metrics.csv``, one row every ``log_every`` steps.
DDPG_COLUMNS = (
    "iteration", "global_step", "wall_time", "steps_per_second", "n_updates", "buffer_fill",
    "actor_loss", "critic_loss",
    "episodes", "episode_return", "episode_length", "success_rate", "collision_rate",
    "timeout_rate",
    "eval_success_rate", "eval_collision_rate", "eval_timeout_rate", "eval_return",
    "eval_path_length", "eval_path_ratio",
)  # fmt: skip


def is_ddpg_run(path: str | Path) -> bool:
    """Whether the run directory ``path`` is a DDPG run (its ``config.yaml`` says so)."""
    try:
        data = yaml.safe_load((Path(path) / "config.yaml").read_text())
    except (OSError, yaml.YAMLError):
        return False
    return isinstance(data, dict) and data.get("algo") == "ddpg"


def actor_network(obs_dim: int, action_dim: int, cfg: DDPGConfig) -> torch.nn.Sequential:
    """The actor as SB3 builds it (``create_mlp(..., squash_output=True)``: linear layers with
    the activation between them and tanh at the end), so SB3's ``actor.mu`` state dict loads."""
    act = {"relu": torch.nn.ReLU, "tanh": torch.nn.Tanh, "elu": torch.nn.ELU}[cfg.activation]
    layers: list[torch.nn.Module] = []
    last = obs_dim
    for width in cfg.hidden_sizes:
        layers += [torch.nn.Linear(last, width), act()]
        last = width
    layers += [torch.nn.Linear(last, action_dim), torch.nn.Tanh()]
    return torch.nn.Sequential(*layers)


def save_model(
    actor: torch.nn.Module,
    cfg: DDPGConfig,
    scenario: str,
    obs_dim: int,
    path: Path,
    extra: dict | None = None,
) -> None:
    """The actor alone (``actor.mu`` of SB3's policy), for evaluation, rendering and export."""
    ckpt.save_atomic(
        {
            "format": MODEL_FORMAT,
            "algo": "ddpg",
            "scenario": scenario,
            "config": cfg.to_dict(),
            "obs_dim": obs_dim,
            "action_dim": 2,
            "model": {k: v.detach().clone() for k, v in actor.state_dict().items()},
            **(extra or {}),
        },
        path,
    )


def evaluate(actor: torch.nn.Module, scenario: Scenario, cfg: DDPGConfig, seeds) -> EpisodeBatch:
    """Run the deterministic policy on one seeded episode per seed (batched)."""

    def act(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return actor(torch.from_numpy(obs)).numpy()

    return run_seeded_episodes(scenario, act, seeds, **env_options(cfg))


def train(
    scenario: str | Scenario,
    cfg: DDPGConfig | None = None,
    out: str | Path = "runs/ddpg",
    resume: bool = False,
    progress: bool = True,
    total_steps: int | None = None,
    stop_at: int | None = None,
) -> TrainResult:
    """Train SB3 DDPG; everything goes to ``out`` (the same files as a PPO run).

    Args:
        scenario: scenario name or YAML path (or a Scenario).
        cfg: hyperparameters; with ``resume`` the checkpoint's are used and this is ignored.
        out: run directory: ``config.yaml``, ``metrics.csv``, ``tb/``, ``checkpoint.pt``,
            ``model.pt`` (the final actor), ``best.pt`` (the actor of the best evaluation).
        resume: continue the run in ``out`` from its ``checkpoint.pt``.
        progress: show a progress bar (or plain lines when not on a terminal).
        total_steps: override ``cfg.total_steps`` (e.g. to extend a resumed run).
        stop_at: stop (with a checkpoint, as on Ctrl-C) once this many steps are done; for
            tests of resuming.
    """
    from stable_baselines3 import DDPG
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

    from deconav.agents.sb3_vec_env import SB3VecEnv

    configure_small_networks()
    out = Path(out)
    label = scenario_label(scenario)
    state = None
    if resume:
        state = ckpt.load_resume(out, CHECKPOINT_FORMAT, label)
        cfg = from_dict(state["config"], out / "checkpoint.pt")
    cfg = cfg or ddpg_config()
    if total_steps is not None:
        cfg = dataclasses.replace(cfg, total_steps=int(total_steps))
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.yaml").write_text(
        yaml.safe_dump({"scenario": label, **cfg.to_dict()}, sort_keys=False)
    )

    sim_threads_before = set_sim_threads(cfg.sim_threads)  # restored at the end
    # -- environments and the SB3 model --------------------------------------------------------
    envs = DecoNavVectorEnv(sc, cfg.num_envs, **env_options(cfg))
    envs.core.sim.seed(training_seeds(cfg.seed, cfg.num_envs))
    venv = SB3VecEnv(envs, reward_scale=cfg.reward_scale)
    obs_dim = int(envs.single_observation_space.shape[0])
    noise = None
    zeros, sigma = np.zeros(2), np.full(2, cfg.noise_sigma)
    if cfg.action_noise == "normal":
        noise = NormalActionNoise(zeros, sigma)
    elif cfg.action_noise == "ou":
        noise = OrnsteinUhlenbeckActionNoise(zeros, sigma, theta=cfg.ou_theta, dt=1.0)
    act_fn = {"relu": torch.nn.ReLU, "tanh": torch.nn.Tanh, "elu": torch.nn.ELU}[cfg.activation]
    model = DDPG(
        "MlpPolicy",
        venv,
        learning_rate=cfg.learning_rate,
        buffer_size=cfg.buffer_size,
        learning_starts=cfg.learning_starts,
        batch_size=cfg.batch_size,
        tau=cfg.tau,
        gamma=cfg.gamma,
        train_freq=(cfg.train_freq, "step"),
        gradient_steps=cfg.gradient_steps,
        action_noise=noise,
        policy_kwargs={
            "net_arch": list(cfg.hidden_sizes),
            "activation_fn": act_fn,
            "optimizer_kwargs": {"fused": True},  # the same Adam, one kernel (as ppo.py's)
        },
        seed=cfg.seed,
        device="cpu",
        verbose=0,
    )
    model.set_logger(Logger(folder=None, output_formats=[]))  # we log; SB3 only records
    buf = model.replay_buffer

    recent: collections.deque = collections.deque(maxlen=100)  # (return, outcome)
    rows, best_eval, wall_offset = 0, -1.0, 0.0
    if state is not None:
        model.policy.load_state_dict(state["policy"])
        model.actor.optimizer.load_state_dict(state["actor_optimizer"])
        model.critic.optimizer.load_state_dict(state["critic_optimizer"])
        _restore_buffer(buf, state["buffer"])
        model.num_timesteps = int(state["global_step"])
        model._n_updates = int(state["n_updates"])
        model._episode_num = int(state["episode_num"])
        envs.reset()  # marks the env started; its state is then overwritten
        envs.core.set_state(ckpt.tensors_to_arrays(state["env"]))
        model._last_obs = state["last_obs"].numpy().copy()
        model._last_episode_starts = np.zeros(cfg.num_envs, dtype=bool)
        _set_np_random(state["np_random"])
        model.action_space.np_random.bit_generator.state = json.loads(state["action_space_rng"])
        rows, best_eval = int(state["iteration"]), float(state["best_eval"])
        wall_offset = float(state["wall_time"])
        recent.extend(tuple(x) for x in state["recent"])

    log = RunLog(
        out, cfg.tensorboard, rows if state is not None else None, model.num_timesteps,
        columns=DDPG_COLUMNS,
    )  # fmt: skip
    bar = Progress(cfg.total_steps, model.num_timesteps, f"ddpg {label}", progress)
    eval_seeds = range(cfg.eval_seed, cfg.eval_seed + cfg.eval_episodes)
    interrupted = StopSignal()
    start_time, start_step = time.perf_counter(), model.num_timesteps

    class Hooks(BaseCallback):
        """Bookkeeping between SB3's steps; see the module docstring for why at rollout start."""

        def __init__(self):
            super().__init__()
            self.stop = False
            self.stopped_at: int | None = None
            self.last_step = model.num_timesteps
            self.last_updates = model._n_updates
            # Episodes and losses since the last row (carried over a checkpoint on resume).
            self.window: dict[str, list] = collections.defaultdict(list)
            self.final_eval: EpisodeBatch | None = None
            self.eval_optimal: np.ndarray | None = None
            self.row_step = model.num_timesteps  # global_step of the last row
            if state is not None:
                self.window.update({k: list(v) for k, v in state["window"].items()})
                self.row_step = int(state["row_step"])

        def _on_training_start(self) -> None:
            if state is not None and state["noise"] is not None and model.action_noise is not None:
                # SB3 resets the noise at the start of learn(); put the saved state back.
                for n, prev in zip(model.action_noise.noises, state["noise"], strict=True):
                    n.noise_prev = prev.numpy().copy()

        def _on_step(self) -> bool:
            dones = self.locals["dones"]
            if dones.any():
                for i in np.flatnonzero(dones):
                    info = self.locals["infos"][i]
                    w = self.window
                    w["r"].append(info["episode"]["r"])
                    w["l"].append(info["episode"]["l"])
                    w["o"].append(info["outcome"])
                    recent.append((info["episode"]["r"], info["outcome"]))
            return not self.stop

        def _on_rollout_start(self) -> None:
            if self.stop:
                return
            now = model.num_timesteps
            self.collect_losses()
            before, self.last_step = self.last_step, now
            halt = interrupted.flag or (stop_at is not None and now >= stop_at)
            if crossed(before, now, cfg.log_every):
                self.write_row(now, evaluate_now=crossed(self.row_step, now, cfg.eval_every))
            if crossed(before, now, 2048):
                bar.update(now, status_text({"steps_per_second": self.rate(now)}, recent))
            if halt or crossed(before, now, cfg.checkpoint_every):
                save_checkpoint(now)
            if halt:
                self.stop, self.stopped_at = True, now

        def collect_losses(self) -> None:
            """The mean losses of the last ``train()`` call, if there was one since the last."""
            if model._n_updates != self.last_updates:
                values = model.logger.name_to_value
                self.window["actor_loss"].append(values.get("train/actor_loss", np.nan))
                self.window["critic_loss"].append(values.get("train/critic_loss", np.nan))
                self.last_updates = model._n_updates

        def rate(self, now: int) -> float:
            return (now - start_step) / max(time.perf_counter() - start_time, 1e-9)

        def write_row(self, now: int, evaluate_now: bool) -> None:
            nonlocal rows, best_eval
            rows += 1
            w = self.window
            row: dict[str, Any] = {
                "iteration": rows,
                "global_step": now,
                "wall_time": wall_offset + time.perf_counter() - start_time,
                "steps_per_second": self.rate(now),
                "n_updates": model._n_updates,
                "buffer_fill": buf.size() * buf.n_envs,
                "actor_loss": float(np.mean(w["actor_loss"])) if w["actor_loss"] else None,
                "critic_loss": float(np.mean(w["critic_loss"])) if w["critic_loss"] else None,
                **episode_row(w["r"], w["l"], w["o"]),
            }
            self.window = collections.defaultdict(list)
            if evaluate_now:
                ev = evaluate(model.actor.mu, sc, cfg, eval_seeds)
                self.final_eval = ev
                if self.eval_optimal is None:  # L* of the (always the same) eval episodes
                    self.eval_optimal = optimal_lengths(sc, ev)
                row.update(eval_row(ev, self.eval_optimal))
                if ev.rate(SUCCESS) > best_eval:  # keep the best evaluated policy
                    best_eval = ev.rate(SUCCESS)
                    save_model(
                        model.actor.mu, cfg, label, obs_dim, out / "best.pt",
                        {"global_step": now, "eval_success": best_eval},
                    )  # fmt: skip
                bar.message(
                    f"step {now:,}: eval success {ev.rate(SUCCESS):.0%} "
                    f"collision {ev.rate(COLLISION):.0%} timeout {ev.rate(TIMEOUT):.0%} "
                    f"({len(eval_seeds)} episodes)"
                )
            self.row_step = now
            log.write(row)

    hooks = Hooks()

    def save_checkpoint(now: int) -> None:
        noises = getattr(model.action_noise, "noises", None)
        ckpt.save_atomic(
            {
                "format": CHECKPOINT_FORMAT,
                "scenario": label,
                "config": cfg.to_dict(),
                "iteration": rows,
                "global_step": now,
                "wall_time": wall_offset + time.perf_counter() - start_time,
                "policy": model.policy.state_dict(),
                "actor_optimizer": model.actor.optimizer.state_dict(),
                "critic_optimizer": model.critic.optimizer.state_dict(),
                "n_updates": model._n_updates,
                "episode_num": model._episode_num,
                "buffer": _buffer_state(buf),
                "env": ckpt.arrays_to_tensors(envs.core.get_state()),
                "last_obs": torch.from_numpy(np.asarray(model._last_obs).copy()),
                "noise": (
                    [torch.from_numpy(np.asarray(n.noise_prev, dtype=np.float64)) for n in noises]
                    if noises is not None and cfg.action_noise == "ou"
                    else None
                ),
                "np_random": _get_np_random(),
                "action_space_rng": json.dumps(model.action_space.np_random.bit_generator.state),
                "recent": [list(x) for x in recent],
                "window": {k: [float(x) for x in v] for k, v in hooks.window.items()},
                "row_step": hooks.row_step,
                "best_eval": best_eval,
            },
            out / "checkpoint.pt",
        )

    torch.set_flush_denormal(True)  # as in ppo.py: Adam's moments decay into slow denormals
    try:
        with interrupted:
            if model.num_timesteps < cfg.total_steps:
                model.learn(
                    cfg.total_steps - model.num_timesteps,
                    callback=hooks,
                    log_interval=None,
                    reset_num_timesteps=state is None,
                )
            if hooks.stopped_at is None:  # finished: the last row, evaluation and checkpoint
                now = model.num_timesteps
                hooks.collect_losses()
                hooks.write_row(now, evaluate_now=True)
                save_checkpoint(now)
    finally:
        torch.set_flush_denormal(False)
        set_sim_threads(sim_threads_before)
        bar.close()
        log.close()

    save_model(model.actor.mu, cfg, label, obs_dim, out / "model.pt")
    done = hooks.stopped_at if hooks.stopped_at is not None else model.num_timesteps
    return TrainResult(
        out,
        done,
        hooks.stopped_at is not None and done < cfg.total_steps,
        hooks.final_eval if hooks.stopped_at is None else None,
        wall_offset + time.perf_counter() - start_time,
    )


_BUFFER_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


def _buffer_state(buf) -> dict[str, Any]:
    filled = buf.buffer_size if buf.full else buf.pos
    out: dict[str, Any] = {"pos": int(buf.pos), "full": bool(buf.full)}
    for name in _BUFFER_ARRAYS:
        out[name] = torch.from_numpy(np.ascontiguousarray(getattr(buf, name)[:filled]))
    return out


def _restore_buffer(buf, saved: dict[str, Any]) -> None:
    n = saved["observations"].shape[0]
    if n > buf.buffer_size or saved["observations"].shape[1:] != buf.observations.shape[1:]:
        raise DecoNavError("checkpoint.pt: buffer: does not fit the run's replay buffer")
    for name in _BUFFER_ARRAYS:
        getattr(buf, name)[:n] = saved[name].numpy()
    buf.pos, buf.full = int(saved["pos"]), bool(saved["full"])


def _get_np_random() -> dict[str, Any]:
    # SB3 samples replay batches and Gaussian noise from the legacy global RNG: save that one.
    kind, keys, pos, has_gauss, cached = np.random.get_state()  # noqa: NPY002
    return {
        "kind": kind,
        "keys": torch.from_numpy(keys.astype(np.int64)),
        "pos": int(pos),
        "has_gauss": int(has_gauss),
        "cached": float(cached),
    }


def _set_np_random(s: dict[str, Any]) -> None:
    keys = s["keys"].numpy().astype(np.uint32)
    np.random.set_state((s["kind"], keys, s["pos"], s["has_gauss"], s["cached"]))  # noqa: NPY002
