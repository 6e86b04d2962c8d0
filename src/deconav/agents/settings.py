"""What every trainer's config shares: YAML reading, typed field checks, the activation names,
and :class:`TrainingEnv`, the environment part nested in each config as ``env``.

The lowest module of :mod:`deconav.agents`' configs: :mod:`~deconav.agents.config` (PPO) and
:mod:`~deconav.agents.ddpg_config` both import from here, and it imports neither.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from deconav import yaml_io
from deconav.envs.options import EnvOptions
from deconav.errors import ConfigError

#: Hidden activations a config may name (built by :func:`deconav.agents.networks.activation`).
ACTIVATIONS = ("tanh", "relu", "elu")

#: Fields that accept null besides those whose default is None.
_OPTIONAL = ("beams", "target_kl", "goal_scale")


@dataclass
class TrainingEnv(EnvOptions):
    """The environment a trainer trains and evaluates on: the env's options (see
    :class:`~deconav.envs.options.EnvOptions`) and the reward."""

    reward: str = "default"
    """Reward preset of :mod:`deconav.envs.reward`: ``base`` (eq. 10 only) or ``default``
    (eq. 10 plus the potential terms of eq. 11-14)."""
    reward_options: dict = dataclasses.field(default_factory=dict)
    """Overrides of reward fields, e.g. ``{c_progress: 5.0}``."""

    def kwargs(self) -> dict[str, Any]:
        """Keyword arguments of the env (the same for training and evaluation)."""
        options = {f.name: getattr(self, f.name) for f in dataclasses.fields(EnvOptions)}
        return {"reward": {"preset": self.reward, **self.reward_options}, **options}


def read_yaml(path: str | Path) -> dict[str, Any]:
    """A YAML mapping of settings from ``path`` (one clear line if missing, a directory,
    unreadable, malformed or not a mapping; ``1e-3`` read as a number)."""
    return yaml_io.read_mapping(path, "config file")


def layered(
    base: Any,
    shipped: Path,
    file: str | Path | None,
    overrides: Mapping[str, Any] | None,
    algo: str,
) -> Any:
    """``base`` with the ``shipped`` YAML, the user's ``file`` (whose ``algo``, if given, must be
    ``algo``), then the command line's ``overrides`` applied (not yet range-checked)."""
    cfg = apply(base, read_yaml(shipped), shipped)
    cfg = dataclasses.replace(cfg, algo=algo)
    if file is not None:
        values = read_yaml(file)
        if "algo" in values and values["algo"] != algo:
            raise ConfigError(file, "algo", f"is {values['algo']!r} but --algo is {algo!r}")
        cfg = apply(cfg, values, file)
    if overrides:
        cfg = apply(cfg, overrides, "--set")
    return cfg


def parse_overrides(items: list[str] | None) -> dict[str, Any]:
    """``["lr=1e-3", "hidden_sizes=[64, 64]"]`` -> ``{"lr": 0.001, ...}`` (values read as YAML)."""
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise ConfigError("--set", item, "expected KEY=VALUE")
        try:
            out[key.strip()] = yaml_io.loads(text, "--set")
        except ConfigError:
            raise ConfigError("--set", key, f"cannot read value {text!r}") from None
    return out


def apply(cfg: Any, values: Mapping[str, Any], source: str | Path | None, prefix: str = "") -> Any:
    """``cfg`` (a config dataclass) with ``values`` set, each checked against the field's type.

    A nested dataclass field (``env``) takes a mapping; its fields are also accepted flat
    (``beams: 36``, as configs and model files before the nesting have them) or dotted
    (``env.beams``)."""
    fields = {f.name: f for f in dataclasses.fields(cfg)}
    nested = {n: getattr(cfg, n) for n in fields if dataclasses.is_dataclass(getattr(cfg, n))}
    changes: dict[str, Any] = {}
    inner: dict[str, dict[str, Any]] = {n: {} for n in nested}
    for key, value in values.items():
        head, dot, rest = key.partition(".")
        if dot and head in nested:
            inner[head][rest] = value
        elif key in nested:
            if not isinstance(value, Mapping):
                raise ConfigError(source, prefix + key, f"expected a mapping, got {value!r}")
            inner[key].update(value)
        elif key in fields:
            default = fields[key].default
            changes[key] = _checked(prefix + key, value, getattr(cfg, key), source, default)
        else:
            owner = next((n for n, sub in nested.items() if key in _names(sub)), None)
            if owner is None:
                known = ", ".join([*fields, *(k for sub in nested.values() for k in _names(sub))])
                raise ConfigError(source, prefix + key, f"unknown hyperparameter; known: {known}")
            inner[owner][key] = value
    for name, sub_values in inner.items():
        if sub_values:
            changes[name] = apply(nested[name], sub_values, source, f"{prefix}{name}.")
    return dataclasses.replace(cfg, **changes)


def _names(obj: Any) -> list[str]:
    return [f.name for f in dataclasses.fields(obj)]


def _checked(key: str, value: Any, current: Any, source, default: Any) -> Any:
    name = key.rpartition(".")[2]
    kind = type(current if current is not None else default)
    if value is None and (default is None or name in _OPTIONAL):
        return None
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(source, key, f"expected true or false, got {value!r}")
        return value
    if kind in (int, float) or name in _OPTIONAL:
        value = _number(key, value, source)
        if name == "beams" or kind is int:
            if float(value) != int(value):
                raise ConfigError(source, key, f"expected an integer, got {value!r}")
            return int(value)
        return float(value)
    if kind is tuple:  # velocity levels: any numbers
        if not isinstance(value, (list, tuple)) or not value:
            raise ConfigError(source, key, f"expected a list of numbers, got {value!r}")
        return tuple(float(_number(key, v, source)) for v in value)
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


def _number(key: str, value: Any, source) -> int | float:
    if isinstance(value, str):  # YAML 1.1 reads 1e-3 (no dot) as a string
        with contextlib.suppress(ValueError):
            value = float(value)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(source, key, f"expected a number, got {value!r}")
    if not math.isfinite(value):
        raise ConfigError(source, key, f"expected a finite number, got {value!r}")
    return value


def raise_first_failed(checks: list[tuple[bool, str, str]], source: str | Path | None) -> None:
    """Raise a :class:`ConfigError` for the first ``(ok, field, problem)`` that is not ok."""
    for ok, key, problem in checks:
        if not ok:
            raise ConfigError(source, key, problem)
