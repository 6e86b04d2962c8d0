"""Checks of command-line values, run when the arguments are parsed: before any work starts.

Each ``*_arg`` function is an argparse ``type``: it returns the value or raises
``argparse.ArgumentTypeError``, which the parser prints as one line naming the option.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable

from deconav.errors import DecoNavError
from deconav.outputs import check_output

MAX_SEED = 2**32 - 1
"""Largest seed (seeds are 32-bit everywhere: NumPy's legacy seeding, suites of S + k)."""

MAX_EPISODES = 1_000_000
"""Most episodes of one evaluation (a million is days of planner time already)."""

MAX_WORKERS = 4 * (os.cpu_count() or 1)
"""Most worker processes: 4 a core (each holds its own simulator and imports; more only
compete for the cores and the memory)."""


def _whole(text: str) -> int:
    try:
        return int(text, 10)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None


def seed_arg(text: str) -> int:
    """A seed: a whole number from 0 to :data:`MAX_SEED`."""
    value = _whole(text)
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"{value}: must be between 0 and {MAX_SEED}")
    return value


def count_arg(limit: int, what: str) -> Callable[[str], int]:
    """An argparse type for a count of ``what`` from 1 to ``limit``."""

    def parse(text: str) -> int:
        value = _whole(text)
        if not 1 <= value <= limit:
            raise argparse.ArgumentTypeError(f"{value}: must be between 1 and {limit:,}")
        return value

    parse.__name__ = what  # argparse names the type in some messages
    return parse


def output_file_arg(*suffixes: str) -> Callable[[str], str]:
    """An argparse type for a file to write (ending in one of ``suffixes`` if given); see
    :func:`~deconav.outputs.check_output`."""

    def parse(text: str) -> str:
        if suffixes and not text.lower().endswith(suffixes):
            raise argparse.ArgumentTypeError(f"{text}: must end in {' or '.join(suffixes)}")
        return _checked(text, directory=False)

    return parse


def output_dir_arg(text: str) -> str:
    """An argparse type for a directory to write into; see :func:`~deconav.outputs.check_output`."""
    return _checked(text, directory=True)


def _checked(text: str, directory: bool) -> str:
    try:
        check_output(text, directory)
    except DecoNavError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text
