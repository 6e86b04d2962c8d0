"""Dataclasses filled from YAML mappings field by field: one type check for every loader.

A field's default says what it takes (bool, int, float, str); lists and tuples are left to the
section's own validation. Every problem is a :class:`ConfigError` naming the file and field.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from deconav.errors import ConfigError


def fill_dataclass(cls: type, values: Any, source: Path, section: str, **extra: Any) -> Any:
    """Build dataclass ``cls`` from a mapping, checking names and types field by field."""
    if values is None:
        values = {}
    if not isinstance(values, Mapping):
        raise ConfigError(source, section, f"expected a mapping, got {values!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs: dict[str, Any] = dict(extra)
    for key, value in values.items():
        where = f"{section}.{key}"
        if key not in fields:
            raise ConfigError(source, where, f"unknown field; known: {', '.join(fields)}")
        default = fields[key].default
        kwargs[key] = _coerce(value, default, source, where)
    try:
        return cls(**kwargs)
    except TypeError as exc:
        raise ConfigError(source, section, str(exc)) from None
    except ConfigError as exc:  # the spec's own check: add the file
        raise ConfigError(source, exc.field, exc.problem) from None


def _coerce(value: Any, default: Any, source: Path, where: str) -> Any:
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(source, where, f"expected true or false, got {value!r}")
        return value
    if isinstance(default, int) and not isinstance(default, bool):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(source, where, f"expected an integer, got {value!r}")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
            raise ConfigError(source, where, f"expected a number, got {value!r}")
        return float(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(source, where, f"expected a string, got {value!r}")
        return value
    return value  # lists and tuples are checked by the section's own validation
