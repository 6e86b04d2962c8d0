"""Hyperparameters of the DDPG baseline and their loading (the counterpart of
:mod:`deconav.agents.config` for the PPO family; both build on :mod:`deconav.agents.settings`).

``ddpg_config(file=None, overrides={"learning_rate": 3e-4})`` gives a :class:`DDPGConfig`: the
dataclass defaults, then the shipped ``configs/ddpg.yaml``, then a user file, then CLI
overrides; unknown keys and bad values are :class:`~deconav.errors.ConfigError`\\ s naming the
file and the field.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from deconav.agents.settings import ACTIVATIONS, TrainingEnv, apply, layered, raise_first_failed
from deconav.envs.options import check_options

CONTINUOUS = "continuous"

#: Exploration noises of :attr:`DDPGConfig.action_noise`.
NOISES = ("normal", "ou", "none")


@dataclass
class DDPGConfig:
    """Everything a DDPG run needs besides the scenario. One field per hyperparameter.

    Defaults follow rl-baselines3-zoo's DDPG settings (Adam 1e-3, buffer 1e6, batch 256, tau
    0.005, gamma 0.99, Gaussian noise 0.1, 10k random warm-up steps), with our PPO's 128-128
    hidden layers and PPO-S's task (shaped reward, x 0.1); see ``docs/training.md``.
    """

    algo: str = "ddpg"
    """Always ``ddpg`` (recorded in ``config.yaml`` and the model file)."""
    total_steps: int = 300_000
    """Environment steps to train for (summed over the parallel environments)."""
    seed: int = 0
    """Seeds the network initialisation, the noise, replay sampling and the training envs."""

    num_envs: int = 16
    """Parallel environments in the batched vector env (one SB3 step steps all of them)."""
    env: TrainingEnv = dataclasses.field(
        default_factory=lambda: TrainingEnv(action_type=CONTINUOUS)
    )
    """The environment, as PPO-S's (:class:`~deconav.agents.settings.TrainingEnv`) but with
    continuous actions. Its fields may also be given flat (``beams: 36``)."""
    reward_scale: float = 0.1
    """Rewards are multiplied by this for learning (as PPO's): Q-values near unit size."""

    # -- DDPG ----------------------------------------------------------------------------------
    learning_rate: float = 1e-3
    """Adam learning rate of the actor and the critic (constant)."""
    buffer_size: int = 1_000_000
    """Replay buffer capacity in transitions."""
    learning_starts: int = 10_000
    """Steps of uniformly random actions before the first update (fills the buffer)."""
    batch_size: int = 256
    """Transitions per gradient step."""
    tau: float = 0.005
    """Polyak coefficient of the target networks."""
    gamma: float = 0.99
    """Discount factor."""
    train_freq: int = 1
    """Update after every this many vector steps (``train_freq * num_envs`` transitions)."""
    gradient_steps: int = 4
    """Gradient steps per update. Updates per transition = gradient_steps / (train_freq *
    num_envs): 0.25 with the defaults (see ``docs/training.md`` for why not 1)."""
    action_noise: str = "normal"
    """Exploration noise added to the actor's action in [-1, 1]: ``normal`` (Gaussian), ``ou``
    (Ornstein-Uhlenbeck) or ``none``."""
    noise_sigma: float = 0.15
    """Standard deviation of the noise, per action dimension (actions span [-1, 1])."""
    ou_theta: float = 0.15
    """Mean-reversion rate of the Ornstein-Uhlenbeck noise."""

    # -- networks ------------------------------------------------------------------------------
    hidden_sizes: list = dataclasses.field(default_factory=lambda: [128, 128])
    """Hidden layer widths of the actor and of the critic (as our PPO's)."""
    activation: str = "relu"
    """Hidden activation (SB3's DDPG default ``relu``; ``tanh`` or ``elu`` also work)."""

    # -- logging, evaluation, checkpoints ------------------------------------------------------
    log_every: int = 10_000
    """Write a ``metrics.csv`` row every this many steps."""
    eval_every: int = 50_000
    """Evaluate the deterministic policy every this many steps (0 = only at the end)."""
    eval_episodes: int = 100
    """Held-out seeded episodes per evaluation (the same set every time)."""
    eval_seed: int = 1_000_000
    """First seed of the evaluation episodes."""
    checkpoint_every: int = 100_000
    """Write a resumable checkpoint every this many steps (and on Ctrl-C and at the end). It
    holds the filled part of the replay buffer: about 260 bytes per transition at 24 beams."""
    checkpoint_seconds: float = 120.0
    """Also write one when the last is this many seconds old (checked between iterations), so
    a kill -9 loses at most this much training plus one iteration."""
    tensorboard: bool = True
    """Write TensorBoard events next to ``metrics.csv``."""
    sim_threads: int = 1
    """Threads of the simulator's compiled step (as PPO's ``sim_threads``)."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def validate(cfg: DDPGConfig, source: str | Path | None = None) -> DDPGConfig:
    """Range checks that single fields cannot do alone."""
    checks = [
        (cfg.algo == "ddpg", "algo", "must be ddpg"),
        (cfg.total_steps > 0, "total_steps", "must be positive"),
        (cfg.seed >= 0, "seed", "must be a whole number >= 0"),
        (cfg.env.action_type == CONTINUOUS, "env.action_type", "DDPG acts continuously"),
        (cfg.num_envs >= 1, "num_envs", "must be at least 1"),
        (cfg.learning_rate > 0, "learning_rate", "must be positive"),
        (cfg.buffer_size >= cfg.num_envs, "buffer_size", "must be at least num_envs"),
        (cfg.learning_starts >= cfg.batch_size, "learning_starts", "must be at least batch_size"),
        (cfg.batch_size >= 1, "batch_size", "must be at least 1"),
        (0.0 < cfg.tau <= 1.0, "tau", "must be in (0, 1]"),
        (0.0 < cfg.gamma <= 1.0, "gamma", "must be in (0, 1]"),
        (cfg.train_freq >= 1, "train_freq", "must be at least 1"),
        (cfg.gradient_steps >= 1, "gradient_steps", "must be at least 1"),
        (cfg.action_noise in NOISES, "action_noise", f"use one of {', '.join(NOISES)}"),
        (cfg.noise_sigma >= 0, "noise_sigma", "must be non-negative"),
        (cfg.activation in ACTIVATIONS, "activation", f"use one of {', '.join(ACTIVATIONS)}"),
        (len(cfg.hidden_sizes) >= 1, "hidden_sizes", "needs at least one layer"),
        (cfg.log_every >= 1, "log_every", "must be at least 1"),
        (cfg.eval_episodes >= 1, "eval_episodes", "must be at least 1"),
        (cfg.sim_threads >= 1, "sim_threads", "must be at least 1"),
    ]
    raise_first_failed(checks, source)
    check_options(cfg.env, source, "env.")
    return cfg


def config_file() -> Path:
    """The shipped ``configs/ddpg.yaml``."""
    from importlib import resources

    return Path(str(resources.files("deconav.agents") / "configs" / "ddpg.yaml"))


def ddpg_config(file: str | Path | None = None, overrides: dict | None = None) -> DDPGConfig:
    """Defaults, ``configs/ddpg.yaml``, ``file``, then ``overrides`` (strictly checked)."""
    return validate(layered(DDPGConfig(), config_file(), file, overrides, "ddpg"), file)


def from_dict(values: dict[str, Any], source: str | Path) -> DDPGConfig:
    """A config saved by a run (``config.yaml``, a model or a checkpoint), checked."""
    return validate(apply(DDPGConfig(), values, source), source)
