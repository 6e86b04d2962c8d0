"""The thread-pool candidates of issue 28, quiet and beside one busy process, in one run.

    python benchmarks/busy_threads.py [--rounds 5] [--seconds 0.4] [--tbb-lib DIR] [--json F]

Each candidate runs in a fresh process (numba fixes its threading layer and libgomp reads its
variables once per process) and steps env2-dynamic, 24 beams, N = 256 as ``sim_rate`` does, for
a fixed time per window (a collapsed pool is 16x slower). Candidates are alternated within each
round, quiet and then beside one CPU-bound competitor that this script starts and stops
(:func:`deconav.bench.busy.alternate`); the ratios are taken within a round, against
``today`` (the 2-thread omp pool as it ran before the defaults) when quiet and against
``one-thread`` when busy, then the median over rounds. ``tbb`` needs the ``tbb`` wheel's
``lib`` directory (``pip install --prefix DIR tbb``), passed as ``--tbb-lib``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

#: name -> (environment changes, what the child does before importing deconav)
CANDIDATES: dict[str, tuple[dict[str, str], str]] = {
    # The pool as before this change: launched from the plain environment, before deconav's
    # defaults could apply (a pool started first is left as it is).
    "today": ({}, "launch"),
    "one-thread": ({"NUMBA_NUM_THREADS": "1"}, "launch"),
    "passive": ({"OMP_WAIT_POLICY": "PASSIVE"}, "launch"),
    "spin-1k": ({"GOMP_SPINCOUNT": "1000"}, "launch"),
    "spin-10k": ({"GOMP_SPINCOUNT": "10000"}, "launch"),
    "workqueue": ({"NUMBA_THREADING_LAYER": "workqueue"}, "launch"),
    "tbb": ({"NUMBA_THREADING_LAYER": "tbb"}, "launch"),
    "tbb-chunk1": ({"NUMBA_THREADING_LAYER": "tbb"}, "chunk1"),
    # As many threads as cores look free at the start (a 0.25 s sample of /proc/stat).
    "adaptive": ({}, "adaptive"),
    # deconav's defaults: nothing set, deconav imported first.
    "deconav-default": ({}, "none"),
    # deconav's defaults with torch imported first (numba then runs on torch's libgomp).
    "torch-first": ({}, "torch"),
}


def free_cores(sample_s: float = 0.25) -> int:
    """Cores not busy over a short sample of /proc/stat (at least one)."""

    def totals() -> tuple[int, int]:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:]]
        return sum(v), v[3] + v[4]  # all, idle + iowait

    a, ia = totals()
    time.sleep(sample_s)
    b, ib = totals()
    cores = len(os.sched_getaffinity(0))
    idle = (ib - ia) / max(1, b - a)
    return max(1, min(cores, round(cores * idle)))


def child(name: str, seconds: float, windows: int) -> None:
    """Measure one candidate in this (fresh) process; prints one JSON line."""
    import numba

    _, how = CANDIDATES[name]
    if how == "adaptive":
        numba.set_num_threads(free_cores())
    elif how == "torch":
        import torch  # noqa: F401
    elif how in ("launch", "chunk1"):
        numba.get_num_threads()  # starts the pool from the environment as given
    if how == "chunk1":
        numba.set_parallel_chunksize(1)
    from deconav.bench.sim import sim_stepper, timed_rate

    run = sim_stepper("env2-dynamic", 24, 256)
    timed_rate(run, 256, seconds)  # warm-up
    rates = [timed_rate(run, 256, seconds) for _ in range(windows)]
    print(
        json.dumps(
            {
                "rate": statistics.median(rates),
                "layer": numba.threading_layer(),
                "threads": numba.get_num_threads(),
            }
        )
    )


def measure(name: str, seconds: float, windows: int, tbb_lib: str | None) -> dict:
    # Imported here: a child must start numba's pool before it imports deconav.sim.
    from deconav.sim.threads import POOL_VARS

    changes, _ = CANDIDATES[name]
    env = {k: v for k, v in os.environ.items() if k not in POOL_VARS}
    env.update(changes)
    if tbb_lib and name.startswith("tbb"):
        env["LD_LIBRARY_PATH"] = tbb_lib + os.pathsep + env.get("LD_LIBRARY_PATH", "")
    argv = [sys.executable, __file__, "--child", name, "--seconds", str(seconds)]
    argv += ["--windows", str(windows)]
    out = subprocess.run(argv, env=env, check=True, capture_output=True, text=True, timeout=600)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--seconds", type=float, default=0.4, help="length of one timed window")
    p.add_argument("--windows", type=int, default=5, help="timed windows per process (median)")
    p.add_argument("--tbb-lib", help="directory with libtbb.so.12 (else tbb is skipped)")
    p.add_argument("--only", help="comma-separated candidates (default all)")
    p.add_argument("--json", help="also write the results here")
    p.add_argument("--child", help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.child:
        child(a.child, a.seconds, a.windows)
        return

    from deconav.bench.busy import alternate
    from deconav.bench.sim import cpu_model

    names = a.only.split(",") if a.only else list(CANDIDATES)
    if not a.tbb_lib:
        names = [n for n in names if not n.startswith("tbb")]
    for ref in ("today", "one-thread"):
        if ref not in names:
            names.insert(0, ref)
    info: dict[str, dict] = {}

    def rate(name: str, busy: bool) -> float:
        r = measure(name, a.seconds, a.windows, a.tbb_lib)
        info[name] = {"layer": r["layer"], "threads": r["threads"]}
        return r["rate"]

    started = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    res = alternate(rate, names, a.rounds)
    for name, r in res.items():
        r.update(info[name])
        for cond, ref in (("quiet", "today"), ("busy", "one-thread")):
            ratios = [
                x / y for x, y in zip(r[f"{cond}_runs"], res[ref][f"{cond}_runs"], strict=True)
            ]
            r[f"{cond}_ratio_vs_{ref}"] = statistics.median(ratios)
    out = {"cpu": cpu_model(), "started": started, "rounds": a.rounds, "candidates": res}
    print(f"{out['cpu']}, {started}, {a.rounds} rounds, env2-dynamic B=24 N=256")
    print(
        f"{'candidate':<16} {'layer':<10} {'thr':>3} {'quiet/s':>10} {'busy/s':>10} "
        f"{'quiet/today':>12} {'busy/1-thread':>14}"
    )
    for name, r in res.items():
        print(
            f"{name:<16} {r['layer']:<10} {r['threads']:>3} {r['quiet']:>10,.0f} "
            f"{r['busy']:>10,.0f} {r['quiet_ratio_vs_today']:>12.2f} "
            f"{r['busy_ratio_vs_one-thread']:>14.2f}"
        )
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=2)


if __name__ == "__main__":
    main()
