"""numba's thread pool as the simulator starts it: fast on a quiet machine, no collapse beside
other work.

Why: numba's ``omp`` layer runs on GNU OpenMP, whose idle workers spin (GOMP_SPINCOUNT 300,000
by default) after every parallel step before they sleep. A batch step takes a fraction of a
millisecond, so the workers never sleep, and beside one other CPU-bound process on two cores the
scheduler treats them as hogs: every step waits for a descheduled thread, and the default pool
was 16x slower than one thread (issue 28; docs/benchmarks.md). With ``OMP_WAIT_POLICY=PASSIVE``
a worker sleeps as soon as its share is done; woken for the next step it is a sleeper the
scheduler lets run at once, so beside a busy process the pool keeps about the one-thread rate,
and alone it loses only the wake-up (measured in the same runs, docs/benchmarks.md).

What :func:`configure_thread_pool` does, once, when ``deconav.sim`` is first imported, before
anything of deconav starts the pool:

- the wait policy: ``OMP_WAIT_POLICY=PASSIVE`` is put into the environment while numba loads
  its OpenMP runtime (which reads it then, once per process) and taken out again afterwards, so
  that torch's own OpenMP runtime and child processes see the environment the user gave;
- ``OMP_NUM_THREADS`` (numba reads only ``NUMBA_NUM_THREADS``): if only it is set, the
  simulator uses that many threads (at most numba's pool) on the importing thread.

When torch was imported first, numba's OpenMP calls bind to the runtime torch loaded (one
runtime for both, its settings read at torch's import): the wait policy then cannot apply, and
``NUMBA_NUM_THREADS=1`` also sets torch to one thread (measured: the SB3 check in
docs/benchmarks.md).

The threading layer stays numba's choice (``omp`` here; ``tbb`` first where it is installed,
whose workers measured as well beside a busy process, and ``workqueue`` is not thread-safe).

The user's choice always wins: a set ``OMP_WAIT_POLICY`` or ``GOMP_SPINCOUNT`` leaves the wait
policy alone, a set ``NUMBA_NUM_THREADS`` the thread count, ``NUMBA_THREADING_LAYER`` is
numba's own; and a pool started before deconav was imported (``numba.get_num_threads()``, a
parallel function of one's own) is left exactly as it started. Jobs that run side by side
should still take one thread each (:func:`deconav.sim.set_sim_threads`, ``sim_threads: 1``).
"""

from __future__ import annotations

import os
from collections.abc import MutableMapping
from typing import Any

import numba
from numba.np.ufunc import parallel as _numba_parallel

from deconav.errors import DecoNavError

#: The wait policy numba's OpenMP workers get unless the user chose one.
WAIT_POLICY = "PASSIVE"
_USER_WAIT = ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")
#: Every environment variable by which a user chooses the pool (each one wins over a default).
POOL_VARS = (
    "NUMBA_NUM_THREADS",
    "OMP_NUM_THREADS",
    "NUMBA_THREADING_LAYER",
    "NUMBA_THREADING_LAYER_PRIORITY",
    *_USER_WAIT,
)

#: What :func:`configure_thread_pool` applied in this process (empty before it ran).
applied: dict[str, Any] = {}


def _omp_num_threads(environ: MutableMapping[str, str]) -> int | None:
    """The first level of ``OMP_NUM_THREADS`` ("4" or "4,2") as a positive int, else None
    (OpenMP runtimes ignore a malformed value too)."""
    value = environ.get("OMP_NUM_THREADS", "").split(",")[0].strip()
    return int(value) if value.isdigit() and int(value) > 0 else None


def configure_thread_pool(environ: MutableMapping[str, str] | None = None) -> dict[str, Any]:
    """Start numba's thread pool with deconav's defaults unless it runs already (see the module
    docstring for what and why). Idempotent.

    Args:
        environ: the process environment to read the user's settings from and to set the wait
            policy in while the pool starts (``os.environ``; another mapping only in tests).

    Returns what was applied: ``{"wait_policy": ..., "threads": ...}``, each None where the
    user's setting (or an already started pool, or a layer without OpenMP) was kept.
    """
    if applied:
        return applied
    env = os.environ if environ is None else environ
    result: dict[str, Any] = {"wait_policy": None, "threads": None}
    if not _numba_parallel._is_initialized:
        set_wait = not any(v in env for v in _USER_WAIT)
        if set_wait:
            env["OMP_WAIT_POLICY"] = WAIT_POLICY
        try:
            numba.get_num_threads()  # starts the pool: loads the layer, which reads the policy
        except ValueError as exc:  # no such layer, or its library is missing
            layer = env.get("NUMBA_THREADING_LAYER", numba.config.THREADING_LAYER)
            reason = " ".join(str(exc).split())
            msg = f"NUMBA_THREADING_LAYER={layer}: numba cannot start it ({reason})"
            raise DecoNavError(msg) from exc
        finally:
            if set_wait:
                del env["OMP_WAIT_POLICY"]
        if set_wait and numba.threading_layer() == "omp":
            result["wait_policy"] = WAIT_POLICY
    omp = _omp_num_threads(env)
    if omp is not None and "NUMBA_NUM_THREADS" not in env:
        result["threads"] = min(omp, numba.config.NUMBA_NUM_THREADS)
        numba.set_num_threads(result["threads"])
    applied.update(result)
    return applied
