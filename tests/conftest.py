"""Shared test helpers."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest


def _start_cli(args: list[str]) -> subprocess.Popen:
    """``deconav ARGS`` in a child process, unbuffered, with pipes (to signal it mid-run)."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen(
        [sys.executable, "-m", "deconav.cli", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )


@pytest.fixture
def start_cli():
    return _start_cli
