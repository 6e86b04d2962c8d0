"""Hyperparameters of the PPO family, the shipped per-variant YAML files, and their loading.

``train_config("ppo-sca", file=None, overrides={"lr": 1e-3})`` gives the :class:`PPOConfig` of a
variant: the dataclass defaults, then ``configs/<variant>.yaml``, then a user file, then CLI
overrides. Unknown keys and wrong types are :class:`~deconav.errors.ConfigError`\\ s naming the
file and the field.
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from deconav.errors import ConfigError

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

    # -- environment ---------------------------------------------------------------------------
    num_envs: int = 32
    """Parallel environments in the batched vector env."""
    reward: str = "default"
    """Reward preset of :mod:`deconav.envs.reward`: ``base`` (eq. 10 only) or ``default``
    (eq. 10 plus the potential terms of eq. 11-14)."""
    reward_options: dict = dataclasses.field(default_factory=dict)
    """Overrides of reward fields, e.g. ``{c_progress: 5.0}``."""
    action_type: str = "discrete"
    """``discrete`` (the paper's 15 velocity levels, categorical policy) or ``continuous``
    (Gaussian policy with a state-independent log-std)."""
    frame_stack: int = 1
    """Observation frames stacked (1 = the latest only)."""
    beams: int | None = None
    """Lidar beams fed to the network; None keeps the scenario's (24 by default)."""
    path_hint: bool = False
    """Observe the direction of the shortest path to the goal (a global planner's hint; not the
    paper's observation)."""
    lidar_scale: str = "linear"
    """Lidar in the observation: ``linear`` (r / r_max) or ``log`` (finer near obstacles)."""
    map_pose: bool = False
    """Observe the robot's pose on the map (x, y, cos and sin of the heading), as a localiser on
    the known floor plan gives it (not the paper's observation)."""
    obstacle_tracks: int = 0
    """Observe the k nearest moving obstacles' positions and velocities, as a people tracker
    reports them (not the paper's observation; see :class:`~deconav.envs.core.EnvConfig`)."""
    action_lookahead: int = 0
    """Observe, for every discrete action, for how many of the next k steps it could be held
    without a collision (map and tracked discs; not the paper's observation; 0 = off)."""
    lookahead_switch: bool = False
    """With ``action_lookahead``: the best of all actions may follow each action's first step
    (is there a way out after it?) instead of the same action held throughout."""
    lookahead_turnback: bool = False
    """With ``action_lookahead``: also observe each action's survival if the tracked discs may
    turn back at any moment (a cautious second prediction)."""
    lookahead_reflect: bool = False
    """With ``action_lookahead``: the predicted discs bounce off the static map (as the
    simulator's carts do) instead of passing through walls."""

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


_FIELDS = {f.name: f for f in dataclasses.fields(PPOConfig)}
_OPTIONAL = ("beams", "target_kl")  # fields that accept null


def variant_file(algo: str) -> Path:
    """The shipped YAML of a variant."""
    if algo not in PPO_VARIANTS:
        raise ConfigError(
            None, "algo", f"unknown algorithm {algo!r}; use {', '.join(PPO_VARIANTS)} or ddpg"
        )
    return Path(str(resources.files("deconav.agents") / "configs" / f"{algo}.yaml"))


def read_yaml(path: str | Path) -> dict[str, Any]:
    """A YAML mapping from ``path`` (a clear error if missing or malformed)."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ConfigError(path, None, "no such file") from None
    except yaml.YAMLError as exc:
        raise ConfigError(path, None, f"malformed YAML: {str(exc).splitlines()[0]}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(path, None, "expected a mapping of hyperparameters")
    return data


def apply(cfg: PPOConfig, values: Mapping[str, Any], source: str | Path | None) -> PPOConfig:
    """``cfg`` with ``values`` set, each checked against the field's type (``cfg`` may be any
    config dataclass, e.g. :class:`~deconav.agents.ddpg_config.DDPGConfig`)."""
    fields = _FIELDS if type(cfg) is PPOConfig else {f.name: f for f in dataclasses.fields(cfg)}
    changes = {}
    for key, value in values.items():
        if key not in fields:
            raise ConfigError(source, key, f"unknown hyperparameter; known: {', '.join(fields)}")
        changes[key] = _checked(key, value, getattr(cfg, key), source, fields[key].default)
    return dataclasses.replace(cfg, **changes)


def _checked(key: str, value: Any, current: Any, source, default: Any) -> Any:
    kind = type(current if current is not None else default)
    if value is None and (default is None or key in _OPTIONAL):
        return None
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(source, key, f"expected true or false, got {value!r}")
        return value
    if kind in (int, float) or key in ("target_kl", "beams"):
        if isinstance(value, str):  # YAML 1.1 reads 1e-3 (no dot) as a string
            with contextlib.suppress(ValueError):
                value = float(value)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(source, key, f"expected a number, got {value!r}")
        if key in ("beams",) or kind is int:
            if float(value) != int(value):
                raise ConfigError(source, key, f"expected an integer, got {value!r}")
            return int(value)
        return float(value)
    if kind is list:
        if not isinstance(value, list) or not all(isinstance(v, int) and v > 0 for v in value):
            raise ConfigError(source, key, f"expected a list of positive integers, got {value!r}")
        return list(value)
    if kind is dict:
        if not isinstance(value, dict):
            raise ConfigError(source, key, f"expected a mapping, got {value!r}")
        return dict(value)
    if not isinstance(value, str):
        raise ConfigError(source, key, f"expected a string, got {value!r}")
    return value


def validate(cfg: PPOConfig, source: str | Path | None = None) -> PPOConfig:
    """Range checks that single fields cannot do alone."""
    checks = [
        (cfg.algo in PPO_VARIANTS, "algo", f"use one of {', '.join(PPO_VARIANTS)}"),
        (cfg.total_steps > 0, "total_steps", "must be positive"),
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
        (
            cfg.action_type in ("discrete", "continuous"),
            "action_type",
            "use discrete or continuous",
        ),
        (cfg.activation in ACTIVATIONS, "activation", f"use one of {', '.join(ACTIVATIONS)}"),
        (len(cfg.hidden_sizes) >= 1, "hidden_sizes", "needs at least one layer"),
        (cfg.ca_segments >= 1, "ca_segments", "must be at least 1"),
        (cfg.aux_logvar_min < cfg.aux_logvar_max, "aux_logvar_min", "must be below aux_logvar_max"),
        (
            not (cfg.aux and cfg.aux_to_policy and cfg.action_type == "continuous"),
            "aux_to_policy",
            "needs discrete actions (one prediction per action); set it false for continuous",
        ),
        (cfg.eval_episodes >= 1, "eval_episodes", "must be at least 1"),
        (cfg.sim_threads >= 1, "sim_threads", "must be at least 1"),
        (cfg.update_threads in (1, 2), "update_threads", "must be 1 or 2"),
    ]
    raise_first_failed(checks, source)
    return cfg


def raise_first_failed(checks: list[tuple[bool, str, str]], source: str | Path | None) -> None:
    """Raise a :class:`ConfigError` for the first ``(ok, field, problem)`` that is not ok."""
    for ok, key, problem in checks:
        if not ok:
            raise ConfigError(source, key, problem)


ACTIVATIONS = ("tanh", "relu", "elu")


def train_config(
    algo: str,
    file: str | Path | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> PPOConfig:
    """The configuration of a run: defaults, the variant's YAML, ``file``, then ``overrides``.

    ``algo="ddpg"`` gives a :class:`~deconav.agents.ddpg_config.DDPGConfig` the same way."""
    if algo == "ddpg":
        from deconav.agents.ddpg_config import ddpg_config

        return ddpg_config(file, overrides)
    shipped = variant_file(algo)
    cfg = apply(PPOConfig(), read_yaml(shipped), shipped)
    cfg = dataclasses.replace(cfg, algo=algo)
    if file is not None:
        values = read_yaml(file)
        if "algo" in values and values["algo"] != algo:
            raise ConfigError(file, "algo", f"is {values['algo']!r} but --algo is {algo!r}")
        cfg = apply(cfg, values, file)
    if overrides:
        cfg = apply(cfg, overrides, "--set")
    return validate(cfg, file)


def parse_overrides(items: list[str] | None) -> dict[str, Any]:
    """``["lr=1e-3", "hidden_sizes=[64, 64]"]`` -> ``{"lr": 0.001, ...}`` (values read as YAML)."""
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise ConfigError("--set", item, "expected KEY=VALUE")
        try:
            out[key.strip()] = yaml.safe_load(text)
        except yaml.YAMLError:
            raise ConfigError("--set", key, f"cannot read value {text!r}") from None
    return out


def env_options(cfg: PPOConfig) -> dict[str, Any]:
    """Keyword arguments of the env that the config decides (the same for training and eval)."""
    reward = {"preset": cfg.reward, **cfg.reward_options}
    opts: dict[str, Any] = {
        "reward": reward,
        "action_type": cfg.action_type,
        "frame_stack": cfg.frame_stack,
        "lidar_scale": cfg.lidar_scale,
        "path_hint": cfg.path_hint,
    }
    if getattr(cfg, "map_pose", False):  # only when on: models saved before it load unchanged
        opts["map_pose"] = True
    if cfg.obstacle_tracks:
        opts["obstacle_tracks"] = cfg.obstacle_tracks
    if getattr(cfg, "action_lookahead", 0):  # discrete actions only: not in DDPG's config
        opts["action_lookahead"] = cfg.action_lookahead
        opts["lookahead_switch"] = cfg.lookahead_switch
        for name in ("lookahead_turnback", "lookahead_reflect"):
            if getattr(cfg, name):  # only when on: models saved before it load unchanged
                opts[name] = True
    if cfg.beams is not None:
        opts["beams"] = cfg.beams
    return opts


def from_dict(values: Mapping[str, Any], source: str | Path) -> PPOConfig:
    """A config saved by a run (``config.yaml`` or a checkpoint), checked."""
    return validate(apply(PPOConfig(), values, source), source)
