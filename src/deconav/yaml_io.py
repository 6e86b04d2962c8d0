"""The one YAML reader of deconav's input files: scenarios, map_server files and configs.

It differs from ``yaml.safe_load`` in two ways that matter to users:

- Numbers in scientific notation without a dot (``1e-6``, ``-5e5``, ``3E+2``) are numbers, as in
  YAML 1.2; PyYAML follows YAML 1.1 and reads them as strings.
- Every way a file can be unusable (missing, a directory, unreadable, not UTF-8, malformed,
  nested too deeply, too big, a top level that is not a mapping) is one
  :class:`~deconav.errors.ConfigError` naming the file, never a traceback.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from deconav.errors import ConfigError

MAX_YAML_BYTES = 16 * 1024 * 1024
"""Largest YAML file read (16 MiB): a building's scenario is a few hundred kB at most."""

MAX_YAML_NODES = 1_000_000
"""Most values a file may hold, counting each use of an alias anew (a 'billion laughs' file of
nested aliases is small on disk but expands beyond any memory)."""


class Loader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that also reads ``1e-6``-style floats (YAML 1.2's float syntax)."""


# YAML 1.1's float pattern requires a dot; this one is YAML 1.2's (plus 1.1's '_' separators and
# .inf/.nan spellings), so 1e-6 and -5e5 resolve to floats. Integers still resolve first.
Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
        |[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


def loads(text: str, source: str | Path | None = None) -> Any:
    """Parse YAML ``text`` (from ``source``, for messages); malformed or overlarge text is a
    :class:`ConfigError`."""
    try:
        data = yaml.load(text, Loader=Loader)  # noqa: S506 - Loader is a SafeLoader
    except yaml.YAMLError as exc:
        raise ConfigError(source, None, f"not valid YAML ({yaml_problem(exc)})") from None
    except RecursionError:
        raise ConfigError(source, None, "not valid YAML (nested too deeply)") from None
    _check_size(data, source)
    return data


def read(path: str | Path, what: str = "file") -> Any:
    """The YAML document in ``path``; ``what`` names the kind of file in messages ("scenario
    file", "map file", ...)."""
    path = Path(file_name(str(path), None, "path"))
    try:
        if path.is_dir():
            raise ConfigError(path, None, f"is a directory, expected a YAML {what}")
        size = path.stat().st_size
        if size > MAX_YAML_BYTES:
            raise ConfigError(
                path, None, f"{size:,} bytes, more than the {MAX_YAML_BYTES:,} a YAML {what} may be"
            )
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(path, None, f"no such {what}") from None
    except UnicodeDecodeError:
        raise ConfigError(path, None, "cannot read: not UTF-8 text") from None
    except OSError as exc:
        raise ConfigError(path, None, f"cannot read: {exc.strerror or exc}") from None
    return loads(text, path)


def read_mapping(path: str | Path, what: str = "file", empty_ok: bool = True) -> dict[str, Any]:
    """:func:`read`, refusing a top level that is not a mapping (an empty file is ``{}`` if
    ``empty_ok``)."""
    data = read(path, what)
    if data is None and empty_ok:
        return {}
    if not isinstance(data, dict):
        found = "nothing" if data is None else f"a {type(data).__name__}"
        raise ConfigError(path, None, f"expected a mapping of fields at the top, found {found}")
    return data


def file_name(value: Any, source: str | Path | None, field: str) -> str:
    """``value`` if it can name a file (a non-empty string without NUL bytes), else a
    :class:`ConfigError` naming ``field``."""
    if not isinstance(value, str) or not value or "\0" in value:
        raise ConfigError(source, field, f"expected a file name, got {value!r}")
    return value


def yaml_problem(exc: yaml.YAMLError) -> str:
    """Where and what a YAML syntax error is, on one line."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    if mark is not None:
        return f"line {mark.line + 1}, column {mark.column + 1}: {problem}"
    return problem


def _check_size(data: Any, source: str | Path | None) -> None:
    """Refuse documents of more than :data:`MAX_YAML_NODES` values (aliases counted per use)."""
    budget = MAX_YAML_NODES
    stack = [data]
    while stack:
        item = stack.pop()
        budget -= 1
        if budget < 0:
            raise ConfigError(
                source, None, f"more than {MAX_YAML_NODES:,} values (aliases expanded)"
            )
        if isinstance(item, dict):
            stack.extend(item.keys())
            stack.extend(item.values())
        elif isinstance(item, list):
            stack.extend(item)
