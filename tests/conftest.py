"""Shared test helpers."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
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


def _held_until_collision(core, action: int, horizon: int) -> int | None:
    """Steps a one-environment NavCore holds ``action`` from its current state before a
    collision (``horizon`` if none; None if it reaches the goal first); the state is put back."""
    state, survived = core.get_state(), horizon
    for t in range(1, horizon + 1):
        core.step(np.array([action]))
        if core.sim.collided[0]:
            survived = t - 1
            break
        if core.sim.reached[0]:
            survived = None
            break
    core.set_state(state)
    return survived


@pytest.fixture
def held_until_collision():
    """The simulator's own answer to the action lookahead: :func:`_held_until_collision`."""
    return _held_until_collision


@pytest.fixture(autouse=True, scope="session")
def _floor_cache_in_a_temporary_directory(tmp_path_factory):
    """Evaluations on site scenarios keep their floors in a temporary cache, not the user's."""
    os.environ.setdefault("DECONAV_FLOOR_CACHE", str(tmp_path_factory.mktemp("floors")))


_ROOM = """\
name: room
description: empty 4 m room, start near (-1, 0), goal near (1, 0)
map:
  resolution: {resolution}
  bounds: [-2.1, -2.1, 2.1, 2.1]
  shapes:
    - {{type: rectangle, center: [0.0, 2.05], size: [4.2, 0.1]}}
    - {{type: rectangle, center: [0.0, -2.05], size: [4.2, 0.1]}}
    - {{type: rectangle, center: [2.05, 0.0], size: [0.1, 4.2]}}
    - {{type: rectangle, center: [-2.05, 0.0], size: [0.1, 4.2]}}
episode:
  start_regions: [[{s0}, {lo}, {s1}, {hi}]]
  goal_regions: [[{g0}, {lo}, {g1}, {hi}]]
"""


@pytest.fixture
def room_yaml(tmp_path):
    """Writes the empty 4 m room (walls at +-2 m; start within ``region`` of (-1, 0), goal within
    it of (1, 0)) as a scenario YAML and returns its path; ``episode`` adds episode fields."""

    def write(resolution: float = 0.02, region: float = 0.02, **episode) -> str:
        text = _ROOM.format(resolution=resolution, lo=-region, hi=region, s0=-1 - region,
                            s1=-1 + region, g0=1 - region, g1=1 + region)  # fmt: skip
        text += "".join(f"  {k}: {v}\n" for k, v in episode.items())
        path = tmp_path / "room.yaml"
        path.write_text(text)
        return str(path)

    return write


def _tensorboard_scalars(logdir) -> dict[str, list[tuple[int, float]]]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(logdir), size_guidance={"scalars": 0})
    acc.Reload()
    return {tag: [(e.step, e.value) for e in acc.Scalars(tag)] for tag in acc.Tags()["scalars"]}


@pytest.fixture
def tensorboard_scalars():
    """Reads every scalar of a TensorBoard log directory: tag -> ``[(step, value), ...]``."""
    return _tensorboard_scalars
