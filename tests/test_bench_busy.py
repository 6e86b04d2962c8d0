"""The busy benchmarks' competitor process: it runs while asked, and never outlives its use.

No timing is asserted: the checks read the process table (/proc), and the waits are bounds on
processes that should end, not measurements.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from deconav.bench.busy import alternate, busy_competitor

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")


def _state(pid: int) -> str | None:
    """The process's state letter (R running, S sleeping, Z zombie, ...), None if gone."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return None


def _children() -> set[int]:
    """This process's child pids."""
    out: set[int] = set()
    for tid in os.listdir(f"/proc/{os.getpid()}/task"):
        with open(f"/proc/{os.getpid()}/task/{tid}/children") as f:
            out.update(int(p) for p in f.read().split())
    return out


def _gone(pid: int, bound_s: float = 30.0) -> bool:
    """Whether ``pid`` has ended (gone or a zombie) within ``bound_s``."""
    deadline = time.monotonic() + bound_s
    while time.monotonic() < deadline:
        if _state(pid) in (None, "Z", "X"):
            return True
        time.sleep(0.05)
    return False


@linux_only
def test_the_competitor_runs_on_the_cpu_and_is_reaped_when_the_block_ends():
    with busy_competitor() as proc:
        assert proc.pid in _children()
        assert _state(proc.pid) == "R"  # CPU-bound: running or waiting for a core, never asleep
    assert proc.returncode is not None
    assert _state(proc.pid) is None  # killed and reaped, no zombie left
    assert proc.pid not in _children()


@linux_only
def test_the_competitor_is_stopped_when_the_benchmark_raises():
    seen: list[int] = []

    def measure(name: str, busy: bool) -> float:
        if busy:
            seen.extend(_children())
            raise RuntimeError("benchmark failed")
        return 1.0

    with pytest.raises(RuntimeError, match="benchmark failed"):
        alternate(measure, ["a", "b"], repeats=2)
    assert len(seen) == 1  # exactly one competitor was running
    assert _state(seen[0]) is None
    assert not _children()


@linux_only
def test_the_competitor_ends_with_a_killed_benchmark():
    """A SIGKILLed benchmark runs no ``finally``; the competitor must end by itself."""
    script = (
        "import sys, time\n"
        "from deconav.bench.busy import busy_competitor\n"
        "with busy_competitor() as p:\n"
        "    print(p.pid, flush=True)\n"
        "    time.sleep(600)\n"
    )
    parent = subprocess.Popen(
        [sys.executable, "-c", script], stdout=subprocess.PIPE, text=True, env=os.environ
    )
    try:
        competitor = int(parent.stdout.readline())
        assert _state(competitor) == "R"
        parent.send_signal(signal.SIGKILL)
        parent.wait(timeout=30)
        assert _gone(competitor)
    finally:
        parent.kill()
        parent.wait()
        parent.stdout.close()


def test_the_competitor_ends_itself_after_its_bound():
    with busy_competitor(max_seconds=0.2) as proc:
        assert proc.wait(timeout=60) == 0  # ended by its own deadline, not killed


def test_alternate_measures_every_name_quiet_and_busy_in_turning_order():
    calls: list[tuple[str, bool]] = []

    def measure(name: str, busy: bool) -> float:
        calls.append((name, busy))
        return {"a": 2.0, "b": 4.0}[name] * (0.5 if busy else 1.0)

    res = alternate(measure, ["a", "b"], repeats=2)
    assert calls == [
        ("a", False), ("b", False), ("a", True), ("b", True),
        ("b", False), ("a", False), ("b", True), ("a", True),
    ]  # fmt: skip
    assert res["a"]["quiet"] == 2.0 and res["a"]["busy"] == 1.0
    assert res["b"]["quiet_runs"] == [4.0, 4.0] and res["b"]["busy"] == 2.0


@linux_only
def test_the_simulator_busy_case_reports_both_settings_and_leaves_no_process():
    from deconav.bench.sim import _busy_case

    row = _busy_case("sim", 24, 16, seconds=0.01, repeats=1)
    for cond in ("quiet", "busy"):
        assert set(row[cond]) == {"configured", "one_thread", "ratio"}
        assert row[cond]["ratio"] == row[cond]["configured"] / row[cond]["one_thread"]
    assert not _children()
