"""DDPG from Stable-Baselines3 on the continuous action space: the paper's off-policy baseline.

The learner is SB3's own ``DDPG`` (a user can rerun it with nothing of ours but the env), driven
on our batched simulator through :class:`~deconav.agents.sb3_vec_env.SB3VecEnv`, on the same task
as PPO-S: the same scenarios, observations, shaped reward (eq. 14) and reward scale, the same
128-128 hidden layers. What this module adds is the run around it, the same as a PPO run's:
``config.yaml``, ``metrics.csv`` (through :class:`~deconav.agents.run_log.RunLog`), TensorBoard,
periodic greedy evaluation on fixed seeded episodes, ``model.pt`` / ``best.pt`` in our own
weights-only format (loaded by :func:`deconav.agents.policy.load_policy` as a Controller),
a resumable ``checkpoint.pt`` and a clean stop on Ctrl-C.

The run lifecycle is :class:`~deconav.agents.run.Run`'s, as PPO's and DAgger's; one SB3
callback, :class:`Bookkeeping`, calls it from inside SB3's loop. Everything that writes (metrics rows, evaluation,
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
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3 import DDPG
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

from deconav.agents import checkpoint as ckpt
from deconav.agents.checkpoint import DDPG_MODEL_FORMAT as MODEL_FORMAT
from deconav.agents.ddpg_config import DDPGConfig, ddpg_config, from_dict
from deconav.agents.networks import activation
from deconav.agents.run import Run, TrainResult, training_seeds
from deconav.agents.run_log import crossed, episode_row, status_text
from deconav.agents.sb3_vec_env import SB3VecEnv
from deconav.envs.episodes import EpisodeBatch, run_seeded_episodes
from deconav.envs.scenario import Scenario
from deconav.envs.vector_env import DecoNavVectorEnv
from deconav.errors import DecoNavError

__all__ = ["CHECKPOINT_FORMAT", "DDPG_COLUMNS", "MODEL_FORMAT", "train"]

#: Written into DDPG checkpoints; see :mod:`deconav.agents.checkpoint`.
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

    return run_seeded_episodes(scenario, act, seeds, **cfg.env.kwargs())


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
        total_steps: override ``cfg.total_steps`` (e.g. to extend a resumed run; below the
            run's progress it is refused).
        stop_at: stop (with a checkpoint, as on Ctrl-C) once this many steps are done; for
            tests of resuming.
    """
    run = Run(
        scenario, cfg, out, resume=resume, checkpoint_format=CHECKPOINT_FORMAT,
        load_config=from_dict, default_config=ddpg_config, total_steps=total_steps,
    )  # fmt: skip
    cfg = run.cfg
    with run:
        envs = DecoNavVectorEnv(run.scenario, cfg.num_envs, seed=cfg.seed, **cfg.env.kwargs())
        envs.core.sim.seed(training_seeds(cfg.seed, cfg.num_envs))
        envs.core.seed_layouts(cfg.seed)  # a site scenario: the run's floors
        model = sb3_model(SB3VecEnv(envs, reward_scale=cfg.reward_scale), cfg)
        book = Bookkeeping(run, model, envs, stop_at)
        if run.state is not None:
            book.restore(run.state)
        run.begin(
            {"scenario": run.label, **cfg.to_dict()}, iteration=book.rows,
            global_step=model.num_timesteps, columns=DDPG_COLUMNS, title=f"ddpg {run.label}",
            progress=progress, tensorboard=cfg.tensorboard,
        )  # fmt: skip
        if model.num_timesteps < cfg.total_steps:
            model.learn(
                cfg.total_steps - model.num_timesteps,
                callback=book,
                log_interval=None,
                reset_num_timesteps=run.state is None,
            )
        if book.stopped_at is None:  # finished: the last row, evaluation and checkpoint
            book.finish()
    book.save_actor(run.out / "model.pt")
    done = book.stopped_at if book.stopped_at is not None else model.num_timesteps
    return TrainResult(
        run.out,
        done,
        book.stopped_at is not None and done < cfg.total_steps,
        book.final_eval if book.stopped_at is None else None,
        run.wall_time(),
    )


def sb3_model(venv: SB3VecEnv, cfg: DDPGConfig) -> DDPG:
    """SB3's DDPG on our vector env, with the config's networks, noise and schedule."""
    noise = None
    zeros, sigma = np.zeros(2), np.full(2, cfg.noise_sigma)
    if cfg.action_noise == "normal":
        noise = NormalActionNoise(zeros, sigma)
    elif cfg.action_noise == "ou":
        noise = OrnsteinUhlenbeckActionNoise(zeros, sigma, theta=cfg.ou_theta, dt=1.0)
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
            "activation_fn": activation(cfg.activation, exact=True),
            "optimizer_kwargs": {"fused": True},  # the same Adam, one kernel (as ppo.py's)
        },
        seed=cfg.seed,
        device="cpu",
        verbose=0,
    )
    model.set_logger(Logger(folder=None, output_formats=[]))  # we log; SB3 only records
    return model


class Bookkeeping(BaseCallback):
    """The run's side of SB3's loop: episodes, metrics rows, evaluation, checkpoints, the stop.

    All of it happens at the start of a rollout (see the module docstring for why). SB3 keeps
    some of the state a resume needs in private fields (``_n_updates``, ``_episode_num``,
    ``_last_obs``, ``_last_episode_starts``): only :meth:`checkpoint` and :meth:`restore`
    touch them.
    """

    def __init__(self, run: Run, model: DDPG, envs: DecoNavVectorEnv, stop_at: int | None):
        super().__init__()
        self.run, self.algo, self.envs, self.stop_at = run, model, envs, stop_at
        self.obs_dim = int(envs.single_observation_space.shape[0])
        self.stop = False
        self.stopped_at: int | None = None
        self.rows = 0  # metrics rows written
        self.recent: collections.deque = collections.deque(maxlen=100)  # (return, outcome)
        # Episodes and losses since the last row (carried over a checkpoint on resume).
        self.window: dict[str, list] = collections.defaultdict(list)
        self.final_eval: EpisodeBatch | None = None
        self.saved_noise: list | None = None
        self._mark()

    def _mark(self) -> None:
        """Where this session starts: the step and update counters, for rates and losses."""
        self.start_step = self.last_step = self.algo.num_timesteps
        self.row_step = self.algo.num_timesteps  # global_step of the last row
        self.last_updates = self.algo._n_updates

    # -- SB3's hooks ---------------------------------------------------------------------------

    def _on_training_start(self) -> None:
        noise = self.algo.action_noise
        if self.saved_noise is not None and noise is not None:
            # SB3 resets the noise at the start of learn(); put the saved state back.
            for n, prev in zip(noise.noises, self.saved_noise, strict=True):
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
                self.recent.append((info["episode"]["r"], info["outcome"]))
        return not self.stop

    def _on_rollout_start(self) -> None:
        if self.stop:
            return
        run, cfg, now = self.run, self.run.cfg, self.algo.num_timesteps
        self.collect_losses()
        before, self.last_step = self.last_step, now
        halt = run.stopping or (self.stop_at is not None and now >= self.stop_at)
        if crossed(before, now, cfg.log_every):
            self.write_row(now, evaluate_now=crossed(self.row_step, now, cfg.eval_every))
        if crossed(before, now, 2048):
            run.progress.update(now, status_text({"steps_per_second": self.rate(now)}, self.recent))
        if halt or run.checkpoint_due(before, now):
            run.save_checkpoint(self.checkpoint(now))
        if halt:
            self.stop, self.stopped_at = True, now

    # -- rows ----------------------------------------------------------------------------------

    def collect_losses(self) -> None:
        """The mean losses of the last ``train()`` call, if there was one since the last."""
        if self.algo._n_updates != self.last_updates:
            values = self.algo.logger.name_to_value
            self.window["actor_loss"].append(values.get("train/actor_loss", np.nan))
            self.window["critic_loss"].append(values.get("train/critic_loss", np.nan))
            self.last_updates = self.algo._n_updates

    def rate(self, now: int) -> float:
        return (now - self.start_step) / max(self.run.elapsed(), 1e-9)

    def write_row(self, now: int, evaluate_now: bool) -> None:
        run, model, w = self.run, self.algo, self.window
        self.rows += 1
        buf = model.replay_buffer
        row: dict[str, Any] = {
            "iteration": self.rows,
            "global_step": now,
            "wall_time": run.wall_time(),
            "steps_per_second": self.rate(now),
            "n_updates": model._n_updates,
            "buffer_fill": buf.size() * buf.n_envs,
            "actor_loss": float(np.mean(w["actor_loss"])) if w["actor_loss"] else None,
            "critic_loss": float(np.mean(w["critic_loss"])) if w["critic_loss"] else None,
            **episode_row(w["r"], w["l"], w["o"]),
        }
        self.window = collections.defaultdict(list)
        if evaluate_now:
            actor = model.actor.mu
            ev = self.final_eval = evaluate(actor, run.scenario, run.cfg, run.eval_seeds)
            row.update(run.evaluation_row(ev, now))
            run.keep_best(ev, self.save_actor, global_step=now)
        self.row_step = now
        run.log.write(row)

    def save_actor(self, path: Path, extra: dict[str, Any] | None = None) -> None:
        """The actor in the model format (``extra``: plain values)."""
        run = self.run
        save_model(self.algo.actor.mu, run.cfg, run.label, self.obs_dim, path, extra)

    def finish(self) -> None:
        """The last row (with an evaluation) and checkpoint of a run that reached its end."""
        now = self.algo.num_timesteps
        self.collect_losses()
        self.write_row(now, evaluate_now=True)
        self.run.save_checkpoint(self.checkpoint(now))

    # -- checkpoints ---------------------------------------------------------------------------

    def checkpoint(self, now: int) -> dict[str, Any]:
        """Everything but the run's own fields of ``checkpoint.pt`` (module docstring)."""
        model, cfg = self.algo, self.run.cfg
        noises = getattr(model.action_noise, "noises", None)
        return {
            "config": cfg.to_dict(),
            "iteration": self.rows,
            "global_step": now,
            "policy": model.policy.state_dict(),
            "actor_optimizer": model.actor.optimizer.state_dict(),
            "critic_optimizer": model.critic.optimizer.state_dict(),
            "n_updates": model._n_updates,
            "episode_num": model._episode_num,
            "buffer": _buffer_state(model.replay_buffer),
            "env": ckpt.arrays_to_tensors(self.envs.core.get_state()),
            "last_obs": torch.from_numpy(np.asarray(model._last_obs).copy()),
            "noise": (
                [torch.from_numpy(np.asarray(n.noise_prev, dtype=np.float64)) for n in noises]
                if noises is not None and cfg.action_noise == "ou"
                else None
            ),
            "np_random": _get_np_random(),
            "action_space_rng": json.dumps(model.action_space.np_random.bit_generator.state),
            "recent": [list(x) for x in self.recent],
            "window": {k: [float(x) for x in v] for k, v in self.window.items()},
            "row_step": self.row_step,
        }

    def restore(self, state: dict[str, Any]) -> None:
        """Continue from :meth:`checkpoint` (call before ``learn``)."""
        model, envs = self.algo, self.envs
        model.policy.load_state_dict(state["policy"])
        model.actor.optimizer.load_state_dict(state["actor_optimizer"])
        model.critic.optimizer.load_state_dict(state["critic_optimizer"])
        _restore_buffer(model.replay_buffer, state["buffer"])
        model.num_timesteps = int(state["global_step"])
        model._n_updates = int(state["n_updates"])
        model._episode_num = int(state["episode_num"])
        envs.reset()  # marks the env started; its state is then overwritten
        envs.core.set_state(ckpt.tensors_to_arrays(state["env"]))
        model._last_obs = state["last_obs"].numpy().copy()
        model._last_episode_starts = np.zeros(envs.num_envs, dtype=bool)
        _set_np_random(state["np_random"])
        model.action_space.np_random.bit_generator.state = json.loads(state["action_space_rng"])
        self.rows = int(state["iteration"])
        self.recent.extend(tuple(x) for x in state["recent"])
        self.saved_noise = state["noise"]
        self._mark()
        self.window.update({k: list(v) for k, v in state["window"].items()})
        self.row_step = int(state["row_step"])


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
