"""One competing CPU-bound process, started and stopped by a benchmark: the "busy" measurements.

A laptop with a browser, an IDE indexing or a second experiment is the normal case, and numba's
thread pool can collapse beside such work (issue 28). The busy numbers of ``deconav bench sim``
and ``bench train`` are the quiet ones again with one such process running; this module owns
that process, so that no benchmark can leave it behind:

- :func:`busy_competitor` stops it when its block ends, also when the block raises;
- the process ends itself after ``max_seconds`` and, on Linux, when its parent dies (a killed
  benchmark runs no ``finally``).
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

# The competitor: a pure-Python loop on one core. It asks Linux to kill it with its parent (and
# exits if the parent is already gone, which the request would miss), says it is ready, then
# spins until its deadline. Reading the clock every 10,000 iterations keeps it CPU-bound.
_SPIN = """
import ctypes, os, sys, time
parent, seconds = int(sys.argv[1]), float(sys.argv[2])
if sys.platform.startswith("linux"):
    ctypes.CDLL(None).prctl(1, 9)  # PR_SET_PDEATHSIG, SIGKILL
if os.getppid() != parent:
    sys.exit(0)
print("ready", flush=True)
end = time.monotonic() + seconds
x = 0
while time.monotonic() < end:
    for _ in range(10_000):
        x += 1
"""

#: The longest a competitor lives if nothing stops it (a bound, not the usual length).
MAX_SECONDS = 1800.0


@contextmanager
def busy_competitor(max_seconds: float = MAX_SECONDS) -> Iterator[subprocess.Popen]:
    """One CPU-bound process for as long as the ``with`` block runs.

    Args:
        max_seconds: the process ends itself after this long even if the block has not ended
            (a bound on a stuck benchmark; a finished block stops it at once).

    Yields the process (``.pid``) once it is spinning; it is killed and reaped when the block
    ends, however it ends.
    """
    proc = subprocess.Popen(
        [sys.executable, "-c", _SPIN, str(os.getpid()), str(float(max_seconds))],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        if proc.stdout is None or proc.stdout.readline().strip() != "ready":
            raise RuntimeError(f"the busy competitor (pid {proc.pid}) did not start")
        yield proc
    finally:
        proc.kill()
        proc.wait()
        if proc.stdout is not None:
            proc.stdout.close()


def alternate(
    measure: Callable[[str, bool], float], names: list[str], repeats: int
) -> dict[str, dict[str, Any]]:
    """Median rates of each of ``names``, quiet and beside one busy process, taken alternately.

    Each round measures every name quietly, then every name again beside one competitor (a
    fresh one per round, stopped before the next quiet stretch); the order of the names turns
    by one each round, so that no name always runs first after a change of conditions. On a
    machine others use too, ratios between names of the same round are the trustworthy
    numbers; the absolute rates move with the other load.

    Args:
        measure: ``measure(name, busy)`` returns one rate.
        names: what to measure.
        repeats: rounds (the medians are over these).

    Returns ``{name: {"quiet": median, "busy": median, "quiet_runs": [...], "busy_runs": [...]}}``.
    """
    runs: dict[str, dict[str, list[float]]] = {n: {"quiet": [], "busy": []} for n in names}
    for r in range(repeats):
        order = names[r % len(names) :] + names[: r % len(names)]
        for name in order:
            runs[name]["quiet"].append(measure(name, False))
        with busy_competitor():
            for name in order:
                runs[name]["busy"].append(measure(name, True))
    return {
        n: {
            "quiet": statistics.median(v["quiet"]),
            "busy": statistics.median(v["busy"]),
            "quiet_runs": v["quiet"],
            "busy_runs": v["busy"],
        }
        for n, v in runs.items()
    }
