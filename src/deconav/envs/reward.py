"""The paper's reward: eq. 10 plus potential-based shaping (eq. 11-14, with the sign slip fixed).

Base reward (eq. 10), per step::

    goal_reward         if the robot centre is within goal_tolerance of the goal (terminal)
    collision_penalty   if any obstacle is within collision_radius of the centre (terminal)
    step_penalty        otherwise

The equation prints +40 / -20 and the text says +60 / -30 twice; ``default`` takes the text,
the ``eq10`` preset the equation.

Shaping (Ng, Harada and Russell 1999): ``F = gamma * Phi(s') - Phi(s)`` with
``Phi = Phi_r + Phi_g + Phi_d``:

- ``Phi_r = -c_progress * distance to goal`` (eq. 11): moving toward the goal is rewarded;
- ``Phi_g = -c_heading * delta_g``, ``delta_g = heading_deadband if |g| <= heading_deadband else |g|``
  (eq. 12), g the heading error in [-pi, pi]: turning toward the goal is rewarded;
- ``Phi_d = +c_clearance * min(clearance, clearance_window)`` (eq. 13, the 2 m diameter window):
  keeping away from obstacles is rewarded.

As printed, eq. 11-12 use ``d(s') - d(s)``, which pays for moving *away* from the goal; the
potential form fixes that. Defaults: shaping discount 1 (``F = Phi(s') - Phi(s)``, the paper's
plain differences) and the potential kept at terminal states, so the shaping terms of an episode
sum to ``Phi(s_T) - Phi(s_0)``: the progress made, nothing for standing still, no bonus for
ending an episode. ``gamma`` = the agent's discount with ``terminal_potential_zero`` gives exact
Ng-Harada-Russell invariance instead; see the two fields for what each choice costs.
Truncation is not terminal: the potential there is the usual one.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from deconav.errors import ConfigError


@dataclass
class RewardConfig:
    """Reward of eq. 10 and the shaping terms of eq. 11-14; every term can be switched off."""

    goal_reward: float = 60.0
    """Paid on reaching the goal (terminal)."""
    collision_penalty: float = -30.0
    """Paid on collision (terminal)."""
    step_penalty: float = -0.15
    """Paid on every other step."""
    shaping: bool = True
    """Master switch for the potential terms (off = plain eq. 10, the paper's ``PPO``)."""
    c_progress: float = 10.0
    """Weight of the goal-distance potential, per metre (eq. 11); 0 switches it off."""
    progress_metric: str = "euclidean"
    """Distance in the potential of eq. 11: ``euclidean`` (the paper's straight line) or
    ``geodesic`` (shortest drivable path on the static map, by fast marching: no local minima
    behind walls). The policy never sees it; it only shapes the reward."""
    geodesic_resolution: float = 0.05
    """Cell size (m) of the fast-marching grid for the geodesic metric."""
    c_heading: float = 1.0
    """Weight of the heading potential, per radian (eq. 12); 0 switches it off."""
    c_clearance: float = 1.0
    """Weight of the obstacle-clearance potential, per metre (eq. 13); 0 switches it off."""
    heading_deadband: float = math.pi / 4
    """Heading errors below this count as this (eq. 12's pi/4)."""
    clearance_window: float = 1.0
    """Clearance is capped here (eq. 13's 1 m, a 2 m diameter window)."""
    gamma: float = 1.0
    """Discount in ``gamma * Phi(s') - Phi(s)``. 1 (the paper's plain differences) by default:
    with gamma < 1 and the negative distance potential, standing still pays
    ``(1 - gamma) * |Phi|`` a step (+0.3 at 3 m with c_progress 10, twice the step penalty), and
    PPO-S learns to stay in place in env2 (measured: 0 % success in 2 M steps). Set it to the
    agent's discount for exact Ng-Harada-Russell policy invariance under discounting."""
    terminal_potential_zero: bool = False
    """Take ``Phi = 0`` at terminal states. Pair it with ``gamma`` = the agent's discount for
    exact policy invariance; with ``gamma = 1`` it would pay ``c_progress * distance`` back on a
    collision (a crash bonus that made PPO-SC crash on purpose, measured), so it is off by
    default and the shaping is the progress made: ``Phi(s_T) - Phi(s_0)`` over an episode."""


PRESETS: dict[str, dict[str, Any]] = {
    "default": {},
    "eq10": {"goal_reward": 40.0, "collision_penalty": -20.0},
    "base": {"shaping": False},
}


def reward_config(spec: str | Mapping[str, Any] | RewardConfig | None, source: str | None = None):
    """A :class:`RewardConfig` from a preset name, a mapping (optionally with ``preset:``), or itself."""
    if isinstance(spec, RewardConfig):
        return spec
    if spec is None:
        spec = "default"
    if isinstance(spec, str):
        spec = {"preset": spec}
    if not isinstance(spec, Mapping):
        raise ConfigError(source, "reward", f"expected a preset name or a mapping, got {spec!r}")
    values = dict(spec)
    preset = values.pop("preset", "default")
    if preset not in PRESETS:
        raise ConfigError(
            source, "reward.preset", f"unknown preset {preset!r}; use {list(PRESETS)}"
        )
    values = {**PRESETS[preset], **values}
    names = {f.name: f for f in dataclasses.fields(RewardConfig)}
    for k, v in values.items():
        if k not in names:
            raise ConfigError(source, f"reward.{k}", f"unknown field; known: {', '.join(names)}")
        if k == "progress_metric":
            if v not in ("euclidean", "geodesic"):
                raise ConfigError(source, f"reward.{k}", f"use euclidean or geodesic, got {v!r}")
            continue
        expect_bool = isinstance(names[k].default, bool)
        number = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
        if not (isinstance(v, bool) if expect_bool else number):
            kind = "true or false" if expect_bool else "a finite number"
            raise ConfigError(source, f"reward.{k}", f"expected {kind}, got {v!r}")
    if not 0 < values.get("gamma", 1.0) <= 1:
        raise ConfigError(source, "reward.gamma", f"must be in (0, 1], got {values['gamma']}")
    if values.get("geodesic_resolution", 0.05) < 0:
        raise ConfigError(source, "reward.geodesic_resolution", "must be >= 0 (0: the map's)")
    return RewardConfig(**values)


def potential_terms(cfg: RewardConfig, goal_dist, heading_err, clearance):
    """The three potentials ``(Phi_r, Phi_g, Phi_d)`` separately (each an array)."""
    abs_g = np.abs(heading_err)
    delta_g = np.where(abs_g <= cfg.heading_deadband, cfg.heading_deadband, abs_g)
    on = 1.0 if cfg.shaping else 0.0
    return (
        -on * cfg.c_progress * np.asarray(goal_dist, dtype=np.float64),
        -on * cfg.c_heading * delta_g,
        on * cfg.c_clearance * np.minimum(clearance, cfg.clearance_window),
    )


def base_reward(cfg: RewardConfig, reached, collided) -> np.ndarray:
    """Eq. 10 for boolean arrays ``reached`` and ``collided`` (collision wins if both)."""
    return np.where(
        collided, cfg.collision_penalty, np.where(reached, cfg.goal_reward, cfg.step_penalty)
    )
