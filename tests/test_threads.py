"""deconav's thread-pool defaults (deconav.sim.threads) and their precedence, in fresh processes.

Each case starts a new interpreter (numba fixes its pool once per process) with a chosen
environment. The wait policy is read back from GNU OpenMP itself: ``OMP_DISPLAY_ENV=VERBOSE``
makes libgomp print the settings it started with, and ``OMP_WAIT_POLICY=PASSIVE`` shows there as
``GOMP_SPINCOUNT = '0'`` (300,000 by default, 30 billion for ACTIVE). With torch in the same
process, which libgomp numba's pool runs on is read from the dynamic loader's own log
(``LD_DEBUG=bindings``), and deconav's parked team from the OS's thread list (its threads are
named ``deconav-omp``).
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


# torch and deconav in one process: which libgomp numba's pool runs on, and what deconav did.
_TORCH_REPORT = """
import json, os, sys, threading
{first}
torch_threads = sys.modules["torch"].get_num_threads() if "torch" in sys.modules else None
{second}
import numba
from deconav.sim import BatchSim, threads
from deconav.envs.scenario import load_scenario
sim = BatchSim(load_scenario("env1-static").world, 64, seed=0)
sim.reset()
sim.step([[0.1, 0.0]] * 64)
torch.ones(1_000_000).add_(1.0)  # one of torch's parallel operators, after the simulator's
maps = {{line.split()[-1] for line in open("/proc/self/maps") if "libgomp" in line}}
print(json.dumps({{
    "applied": threads.applied,
    "named_os_threads": [open(f"/proc/self/task/{{t}}/comm").read().strip()
                         for t in os.listdir("/proc/self/task")].count("deconav-omp"),
    "torch_threads_before": torch_threads,
    "torch_threads": torch.get_num_threads(),
    "numba_threads": numba.get_num_threads(),
    "py_threads": [t.name for t in threading.enumerate()],
    "libgomps": sorted(os.path.realpath(p) for p in maps),
}}))
"""
_TORCH_FIRST = ("import torch", "import deconav.sim")
_DECONAV_FIRST = ("import deconav.sim", "import torch")


def _bound_to(ld_debug: str, caller: str, symbol: str) -> set[str]:
    """The files the dynamic loader bound ``symbol`` of ``caller`` (a file-name fragment) to,
    from its ``LD_DEBUG=bindings`` log."""
    pattern = rf"binding file (\S*{re.escape(caller)}\S*) \[\d+\] to (\S+) \[\d+\]: normal symbol `{symbol}'"
    return {os.path.realpath(m.group(2)) for m in re.finditer(pattern, ld_debug)}


def _run_torch(
    order: tuple[str, str], env_changes: dict[str, str] | None = None, tmp_path=None
) -> tuple[dict, str]:
    """torch and deconav.sim imported in ``order`` in a fresh process; returns its report and,
    with ``tmp_path``, the loader's binding log."""
    env = {k: v for k, v in os.environ.items() if k not in POOL_VARS}
    env.update(env_changes or {})
    if tmp_path is not None:
        env.update(LD_DEBUG="bindings", LD_DEBUG_OUTPUT=str(tmp_path / "ld"))
    code = _TORCH_REPORT.format(first=order[0], second=order[1])
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True,
        timeout=300,
    )  # fmt: skip
    log = "".join(p.read_text() for p in tmp_path.glob("ld*")) if tmp_path is not None else ""
    return json.loads(out.stdout.strip().splitlines()[-1]), log


@TWO_CORES
def test_torch_first_numba_runs_on_torchs_libgomp_which_deconav_throttles(tmp_path):
    report, log = _run_torch(_TORCH_FIRST, tmp_path=tmp_path)
    torch_gomp = {p for p in report["libgomps"] if "/torch/" in p}
    assert len(torch_gomp) == 1 and len(report["libgomps"]) == 2  # torch's and the system's
    # numba's OpenMP calls go to torch's copy, the one deconav found loaded before it.
    assert _bound_to(log, "omppool", "GOMP_parallel") == torch_gomp
    assert {os.path.realpath(report["applied"]["runtime"])} == torch_gomp
    cpus = len(os.sched_getaffinity(0))
    assert report["applied"]["wait_policy"] == "throttled"
    assert report["applied"]["throttle_team"] == cpus
    # The parked team: its host thread and cpus - 1 workers, named for it by the OS; with the
    # pool's own worker, more OpenMP threads than CPUs (libgomp's short-spin rule).
    assert report["named_os_threads"] == cpus
    assert "deconav-omp" in report["py_threads"]
    assert report["torch_threads"] == report["torch_threads_before"] == cpus  # torch's own


def test_deconav_first_torch_shares_the_passive_libgomp_deconav_loaded(tmp_path):
    report, log = _run_torch(_DECONAV_FIRST, {"OMP_DISPLAY_ENV": "VERBOSE"}, tmp_path)
    (system_gomp,) = report["libgomps"]  # torch never loads its own copy
    assert "/torch/" not in system_gomp
    assert _bound_to(log, "omppool", "GOMP_parallel") == {system_gomp}
    assert _bound_to(log, "libtorch_cpu", "GOMP_parallel") == {system_gomp}
    applied = report["applied"]
    assert (applied["wait_policy"], applied["runtime"], applied["throttle_team"]) == (
        "PASSIVE", None, None,
    )  # fmt: skip
    assert report["named_os_threads"] == 0


@pytest.mark.parametrize(
    "changes",
    [
        {"OMP_WAIT_POLICY": "ACTIVE"},
        {"GOMP_SPINCOUNT": "300000"},
        {"NUMBA_THREADING_LAYER": "workqueue"},
    ],
)
def test_torch_first_a_user_wait_setting_or_layer_wins(changes):
    report, _ = _run_torch(_TORCH_FIRST, changes)
    assert (report["applied"]["wait_policy"], report["applied"]["throttle_team"]) == (None, None)
    assert report["named_os_threads"] == 0  # no parked team


@TWO_CORES
@pytest.mark.parametrize(
    "changes,first,numba_threads",
    [
        # numba passes its count to omp_set_num_threads when its pool starts, and torch reads
        # it back from the runtime they share: numba's own effect, what that user gets.
        ({"NUMBA_NUM_THREADS": "1"}, "import torch", 1),
        # torch read it at its import; deconav gives numba the same and keeps torch's.
        ({"OMP_NUM_THREADS": "1"}, "import torch", 1),
        # torch's own setting survives numba's pool start (it set torch to all cores before).
        ({}, "import torch; torch.set_num_threads(1)", 2),
    ],
)
def test_torch_first_a_user_thread_count_wins(changes, first, numba_threads):
    report, _ = _run_torch((first, "import deconav.sim"), changes)
    assert (report["numba_threads"], report["torch_threads"]) == (numba_threads, 1)


def test_torch_first_a_pool_started_before_deconav_is_left_alone():
    report, _ = _run_torch(("import torch, numba; numba.get_num_threads()", "import deconav.sim"))
    applied = report["applied"]
    assert (applied["wait_policy"], applied["runtime"], applied["throttle_team"]) == (None,) * 3
    assert report["named_os_threads"] == 0
