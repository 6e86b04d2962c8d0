"""Hyperparameters of the PPO family, the shipped per-variant YAML files, and their loading.

``train_config("ppo-sca", file=None, overrides={"lr": 1e-3})`` gives the :class:`PPOConfig` of a
variant: the dataclass defaults, then ``configs/<variant>.yaml``, then a user file, then CLI
overrides. Unknown keys and wrong types are :class:`~deconav.errors.ConfigError`\\ s naming the
file and the field.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from deconav.agents.ddpg_config import DDPGConfig, ddpg_config
from deconav.agents.settings import (
    ACTIVATIONS,
    TrainingEnv,
    apply,
    layered,
    parse_overrides,
    raise_first_failed,
)
from deconav.envs.options import check_options
from deconav.errors import ConfigError

__all__ = ["PPO_VARIANTS", "PPOConfig", "from_dict", "parse_overrides", "train_config"]

#: The variants of the paper (plus ``ppo-sca``, both extensions together).
PPO_VARIANTS = ("ppo", "ppo-s", "ppo-sc", "ppo-sa", "ppo-sca")


@dataclass
class PPOConfig:
    """Everything a PPO-family run needs besides the scenario. One field per hyperparameter."""

    algo: str = "ppo-s"
    """Variant name, one of :data:`PPO_VARIANTS` (informational; the switches below decide)."""
    total_steps: int = 1_000_000
    """Environment steps to train for (summed over the parallel environments)."""
    seed: int = 0
    """Seeds the network initialisation, action sampling and the training environments."""

    num_envs: int = 32
    """Parallel environments in the batched vector env."""
    env: TrainingEnv = dataclasses.field(default_factory=TrainingEnv)
    """The environment: reward, actions and observation options
    (:class:`~deconav.agents.settings.TrainingEnv`). Its fields may also be given flat
    (``beams: 36``, ``--set action_lookahead=10``), as configs and models before it have them."""

    # -- PPO (eq. 1-6) -------------------------------------------------------------------------
    n_steps: int = 128
    """Steps per environment per rollout; the batch is ``num_envs * n_steps``."""
    gamma: float = 0.99
    """Discount factor (also used by the shaping potential)."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    lr: float = 3e-4
    """Adam learning rate."""
    anneal_lr: bool = True
    """Decay the learning rate linearly to 0 over ``total_steps``."""
    update_epochs: int = 10
    """Passes over each rollout."""
    num_minibatches: int = 4
    """Minibatches per pass."""
    clip_coef: float = 0.2
    """Surrogate clipping epsilon."""
    clip_vloss: bool = False
    """Clip the value loss around the old values as well."""
    ent_coef: float = 0.01
    """Entropy bonus coefficient c_e."""
    vf_coef: float = 0.5
    """Value loss coefficient c_v."""
    max_grad_norm: float = 0.5
    """Gradient-norm clipping threshold."""
    target_kl: float | None = 0.03
    """Stop the epochs of an update once the approximate KL exceeds this (None = never)."""
    norm_adv: bool = True
    """Normalise advantages per minibatch."""
    reward_scale: float = 0.1
    """Rewards are multiplied by this for learning (logs show the unscaled ones); keeps value
    targets near unit size with the +60 / -30 outcome rewards."""

    # -- networks (eq. 7-9) --------------------------------------------------------------------
    hidden_sizes: list = dataclasses.field(default_factory=lambda: [128, 128])
    """Hidden layer widths of the actor and of the critic (separate networks)."""
    activation: str = "tanh"
    """Hidden activation: ``tanh``, ``relu`` or ``elu``."""
    init_log_std: float = -0.5
    """Initial log standard deviation of the Gaussian policy (continuous actions)."""

    # -- credit assignment, PPO-SC (design section 3) -------------------------------------------
    credit_assignment: bool = False
    """Redistribute the outcome reward over segments and mix the two advantages (eq. 15-17)."""
    ca_segments: int = 4
    """Number of segments N per episode fragment (eq. 16)."""
    ca_kappa: float = 0.5
    """Weight kappa of the original advantage AF_old (eq. 17)."""
    ca_lambda: float = 0.5
    """Weight lambda of the redistributed advantage AF_new (eq. 17)."""

    # -- auxiliary reward model, PPO-SA (design section 4) -------------------------------------
    aux: bool = False
    """Heads on the actor's hidden layer predict the reward's mean and variance (eq. 18-19)."""
    aux_coef: float = 0.1
    """Coefficient of the auxiliary Gaussian NLL loss."""
    aux_beta: float = 0.5
    """beta-NLL weight of the auxiliary loss (0 = eq. 19 exactly; see
    :func:`~deconav.agents.advantages.gaussian_nll`)."""
    aux_feature_grad: float = 1.0
    """Scale of the auxiliary loss's gradient into the actor's hidden layers (1 = the loss
    shapes the policy's features fully, 0 = the heads learn on detached features)."""
    aux_to_policy: bool = True
    """Feed the detached predicted mean and std of every action to the action head."""
    aux_logvar_min: float = -10.0
    """Lower clamp of the predicted log-variance."""
    aux_logvar_max: float = 5.0
    """Upper clamp of the predicted log-variance."""

    # -- starting point --------------------------------------------------------------------------
    init_model: str = ""
    """A model file or run directory whose weights start the run (e.g. a student of
    ``deconav imitate``); its observation, actions and networks must match. Empty: a fresh
    orthogonal initialisation."""
    actor_frozen_steps: int = 0
    """For this many steps at the start only the critic (and auxiliary heads) learn: a critic that
    starts cold would otherwise unlearn a good ``init_model`` policy with noisy advantages."""

    # -- logging, evaluation, checkpoints ------------------------------------------------------
    eval_every: int = 100_000
    """Evaluate the greedy policy every this many steps (0 = only at the end)."""
    eval_episodes: int = 100
    """Held-out seeded episodes per evaluation (the same set every time)."""
    eval_seed: int = 1_000_000
    """First seed of the evaluation episodes (training never draws episodes from seeds)."""
    checkpoint_every: int = 200_000
    """Write a resumable checkpoint every this many steps (and on Ctrl-C and at the end)."""
    checkpoint_seconds: float = 120.0
    """Also write one when the last is this many seconds old (checked between iterations), so
    a kill -9 loses at most this much training plus one iteration."""
    tensorboard: bool = True
    """Write TensorBoard events next to ``metrics.csv``."""
    sim_threads: int = 1
    """Threads of the simulator's compiled step (the networks always use one). One leaves the
    other core to a second run: with two threads each, two runs side by side on 2 cores went
    5.5x slower (docs/benchmarks.md); alone, a second thread gains a few per cent at most."""
    update_threads: int = 2
    """1 or 2. With 2 the critic's half of each minibatch step (forward, value losses, backward)
    runs in a second thread beside the actor's half. The networks share no parameters, so the
    gradients, and the whole run, are bitwise those of one thread (tested), and a run alone on
    2 cores trains 1.3-1.5x faster; two runs side by side lose nothing to it (they time-share;
    docs/benchmarks.md). Each thread runs its tensor operations itself: torch's own pool stays
    at one thread."""

    @property
    def batch_size(self) -> int:
        return self.num_envs * self.n_steps

    @property
    def minibatch_size(self) -> int:
        return self.batch_size // self.num_minibatches

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def variant_file(algo: str) -> Path:
    """The shipped YAML of a variant."""
    if algo not in PPO_VARIANTS:
        raise ConfigError(
            None, "algo", f"unknown algorithm {algo!r}; use {', '.join(PPO_VARIANTS)} or ddpg"
        )
    return Path(str(resources.files("deconav.agents") / "configs" / f"{algo}.yaml"))


def validate(cfg: PPOConfig, source: str | Path | None = None) -> PPOConfig:
    """Range checks that single fields cannot do alone."""
    checks = [
        (cfg.algo in PPO_VARIANTS, "algo", f"use one of {', '.join(PPO_VARIANTS)}"),
        (cfg.total_steps > 0, "total_steps", "must be positive"),
        (cfg.seed >= 0, "seed", "must be a whole number >= 0"),
        (cfg.num_envs >= 1, "num_envs", "must be at least 1"),
        (cfg.n_steps >= 1, "n_steps", "must be at least 1"),
        (0.0 < cfg.gamma <= 1.0, "gamma", "must be in (0, 1]"),
        (0.0 <= cfg.gae_lambda <= 1.0, "gae_lambda", "must be in [0, 1]"),
        (cfg.lr > 0, "lr", "must be positive"),
        (cfg.update_epochs >= 1, "update_epochs", "must be at least 1"),
        (
            1 <= cfg.num_minibatches <= cfg.batch_size,
            "num_minibatches",
            "must be between 1 and num_envs * n_steps",
        ),
        (cfg.activation in ACTIVATIONS, "activation", f"use one of {', '.join(ACTIVATIONS)}"),
        (len(cfg.hidden_sizes) >= 1, "hidden_sizes", "needs at least one layer"),
        (cfg.ca_segments >= 1, "ca_segments", "must be at least 1"),
        (cfg.aux_logvar_min < cfg.aux_logvar_max, "aux_logvar_min", "must be below aux_logvar_max"),
        (
            not (cfg.aux and cfg.aux_to_policy and cfg.env.action_type == "continuous"),
            "aux_to_policy",
            "needs discrete actions (one prediction per action); set it false for continuous",
        ),
        (cfg.eval_episodes >= 1, "eval_episodes", "must be at least 1"),
        (cfg.sim_threads >= 1, "sim_threads", "must be at least 1"),
        (cfg.update_threads in (1, 2), "update_threads", "must be 1 or 2"),
    ]
    raise_first_failed(checks, source)
    check_options(cfg.env, source, "env.")
    return cfg


def train_config(
    algo: str,
    file: str | Path | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> PPOConfig | DDPGConfig:
    """The configuration of a run: defaults, the variant's YAML, ``file``, then ``overrides``.

    ``algo="ddpg"`` gives a :class:`~deconav.agents.ddpg_config.DDPGConfig` the same way."""
    if algo == "ddpg":
        return ddpg_config(file, overrides)
    shipped = variant_file(algo)
    return validate(layered(PPOConfig(), shipped, file, overrides, algo), file)


def from_dict(values: Mapping[str, Any], source: str | Path) -> PPOConfig:
    """A config saved by a run (``config.yaml`` or a checkpoint), checked."""
    return validate(apply(PPOConfig(), values, source), source)
