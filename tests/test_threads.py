"""deconav's thread-pool defaults (deconav.sim.threads) and their precedence, in fresh processes.

Each case starts a new interpreter (numba fixes its pool once per process) with a chosen
environment. The wait policy is read back from GNU OpenMP itself: ``OMP_DISPLAY_ENV=VERBOSE``
makes libgomp print the settings it started with, and ``OMP_WAIT_POLICY=PASSIVE`` shows there as
``GOMP_SPINCOUNT = '0'`` (300,000 by default, 30 billion for ACTIVE).
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys

import pytest

from deconav.sim.threads import POOL_VARS

_REPORT = """
import json, os, sys
{before}
import numba
import deconav.sim
from deconav.sim import BatchSim, threads
from deconav.envs.scenario import load_scenario
sim = BatchSim(load_scenario("env1-static").world, 64, seed=0)
sim.reset()
sim.step([[0.1, 0.0]] * 64)
print(json.dumps({{
    "layer": numba.threading_layer(),
    "threads": numba.get_num_threads(),
    "serial": sim._serial,
    "applied": threads.applied,
    "env_wait_policy": os.environ.get("OMP_WAIT_POLICY"),
}}))
"""

TWO_CORES = pytest.mark.skipif(
    len(os.sched_getaffinity(0)) < 2, reason="needs two cores (a one-core pool has one thread)"
)


def _run(env_changes: dict[str, str], before: str = "") -> tuple[dict, int | None]:
    """Import deconav.sim in a fresh process; returns its report and libgomp's spin count
    (None when numba runs no OpenMP)."""
    env = {k: v for k, v in os.environ.items() if k not in POOL_VARS}
    env.update(env_changes, OMP_DISPLAY_ENV="VERBOSE")
    out = subprocess.run(
        [sys.executable, "-c", _REPORT.format(before=before)],
        env=env, capture_output=True, text=True, check=True, timeout=300,
    )  # fmt: skip
    spins = re.findall(r"GOMP_SPINCOUNT = '(\d+)'", out.stderr)
    return json.loads(out.stdout.strip().splitlines()[-1]), int(spins[-1]) if spins else None


def test_default_is_a_passive_omp_pool_and_leaves_the_environment_as_given():
    report, spins = _run({})
    assert report["layer"] == "omp"
    assert spins == 0  # workers sleep at once
    assert report["applied"]["wait_policy"] == "PASSIVE"
    assert report["env_wait_policy"] is None  # taken out again after the pool started


@pytest.mark.parametrize(
    "var,value,expected_spins",
    [("OMP_WAIT_POLICY", "ACTIVE", 30_000_000_000), ("GOMP_SPINCOUNT", "1234", 1234)],
)
def test_a_user_wait_setting_wins(var, value, expected_spins):
    report, spins = _run({var: value})
    assert spins == expected_spins
    assert report["applied"]["wait_policy"] is None
    assert report["env_wait_policy"] == (value if var == "OMP_WAIT_POLICY" else None)


@pytest.mark.parametrize(
    "changes",
    [
        {"NUMBA_THREADING_LAYER": "workqueue"},
        {"NUMBA_THREADING_LAYER_PRIORITY": "workqueue omp tbb"},
    ],
)
def test_a_user_threading_layer_wins(changes):
    report, spins = _run(changes)
    assert report["layer"] == "workqueue"
    assert spins is None  # no OpenMP runtime loaded
    assert report["applied"]["wait_policy"] is None


@TWO_CORES
def test_omp_num_threads_sets_the_simulator_threads_unless_numba_num_threads_is_set():
    report, _ = _run({"OMP_NUM_THREADS": "1"})
    assert (report["threads"], report["serial"], report["applied"]["threads"]) == (1, True, 1)
    report, _ = _run({"OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "2"})
    assert (report["threads"], report["serial"], report["applied"]["threads"]) == (2, False, None)
    report, _ = _run({"NUMBA_NUM_THREADS": "1"})
    assert (report["threads"], report["serial"]) == (1, True)
    report, _ = _run({})  # nothing set: the whole pool
    assert (report["threads"], report["serial"]) == (2, False)


def test_a_pool_started_before_deconav_is_left_as_it_started():
    report, spins = _run({}, before="import numba; numba.get_num_threads()")
    assert spins == 300_000  # libgomp's own default: deconav came too late, and changed nothing
    assert (report["applied"]["wait_policy"], report["applied"]["threads"]) == (None, None)


def test_an_unknown_threading_layer_is_one_error_line():
    env = {k: v for k, v in os.environ.items() if k not in POOL_VARS}
    env["NUMBA_THREADING_LAYER"] = "nonsense"
    out = subprocess.run(
        [sys.executable, "-m", "deconav.cli", "scenarios"],
        env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "deconav: error: NUMBA_THREADING_LAYER=nonsense: numba cannot start it (The threading "
        "layer requested 'nonsense' is unknown to Numba.)"
    ]
