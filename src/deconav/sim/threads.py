"""numba's thread pool as the simulator starts it: fast on a quiet machine, no collapse beside
other work, whichever of torch and deconav is imported first.

Why: numba's ``omp`` layer runs on GNU OpenMP (libgomp), whose idle workers spin (GOMP_SPINCOUNT
300,000 by default) after every parallel step before they sleep. A batch step takes a fraction
of a millisecond, so the workers never sleep, and beside one other CPU-bound process on two
cores the scheduler treats them as hogs: every step waits for a descheduled thread, and the
default pool was 16x slower than one thread (issue 28; docs/benchmarks.md). A worker that waits
passively sleeps as soon as its share is done; woken for the next step it is a sleeper the
scheduler lets run at once, so beside a busy process the pool keeps about the one-thread rate,
and alone it loses only the wake-up (measured in the same runs, docs/benchmarks.md).

Which libgomp numba's pool runs on depends on the import order (checked with the loader's own
``LD_DEBUG=bindings`` in tests/test_threads.py):

- deconav first: numba's ``omppool`` loads the system's ``libgomp.so.1.0.0``, which reads its
  settings from the environment at that moment, once. torch, imported later, asks for
  ``libgomp.so.1``, finds that library (its soname) loaded and uses it too: one runtime.
- torch first (the order of every Stable-Baselines3 script, and of ``deconav.agents``): torch
  loads its own ``torch/lib/libgomp.so.1`` into the global symbol scope (``libtorch_global_deps``
  with ``RTLD_GLOBAL``), and that copy read the environment at ``import torch``. ``omppool``
  still loads the system file (its name differs), but the loader binds its ``GOMP_parallel``,
  ``omp_set_num_threads`` ... to the copy in the global scope first: again one runtime, the
  same thread team as torch's operators, and its wait policy was fixed before deconav ran.
  (So ``NUMBA_NUM_THREADS=1``, which numba passes to ``omp_set_num_threads`` when its pool
  starts, also puts torch at one thread, in either order.) Stepping the simulator on the
  calling thread does not help here: it is torch's spinning workers that collapse beside a busy
  process (SB3 PPO at 0.09-0.13 of ``NUMBA_NUM_THREADS=1``, docs/benchmarks.md).

What :func:`configure_thread_pool` does, once, when ``deconav.sim`` is first imported, before
anything of deconav starts the pool:

- the wait policy, when deconav's import loads the runtime: ``OMP_WAIT_POLICY=PASSIVE`` is put
  into the environment while numba loads libgomp and taken out again afterwards, so that child
  processes (and anything that reads the environment later) see what the user gave;
- the wait policy, when a libgomp was loaded before (torch's): libgomp's documented rule (GCC
  manual, GOMP_SPINCOUNT) spins only 100 times, not 300,000, while it manages more OpenMP
  threads than the process has CPUs. A parked thread of deconav starts one team of as many
  threads as CPUs in that runtime and keeps it, asleep: from then on every team of two or more
  threads (numba's, torch's) waits that way, and torch keeps its thread count. Idle, it costs
  the parked threads (no CPU). Other OpenMP runtimes (LLVM's, Intel's) are left as they are;
- the thread count of a runtime loaded before (torch's): numba's pool start passes numba's
  count to ``omp_set_num_threads``, which put torch back at every core after the user had set
  it (``OMP_NUM_THREADS=1``, ``torch.set_num_threads(1)``); deconav sets it back to what it was
  unless ``NUMBA_NUM_THREADS`` is set (numba gives its own count with every parallel call);
- ``OMP_NUM_THREADS`` (numba reads only ``NUMBA_NUM_THREADS``): if only it is set, the
  simulator uses that many threads (at most numba's pool) on the importing thread.

The threading layer stays numba's choice (``omp`` here; ``tbb`` first where it is installed,
whose workers measured as well beside a busy process, and ``workqueue`` is not thread-safe).

The user's choice always wins: a set ``OMP_WAIT_POLICY`` or ``GOMP_SPINCOUNT`` leaves the wait
policy alone (both ways), a set ``NUMBA_NUM_THREADS`` the thread count,
``NUMBA_THREADING_LAYER`` is numba's own (with a layer other than ``omp`` deconav touches no
OpenMP runtime); and a pool started before deconav was imported (``numba.get_num_threads()``, a
parallel function of one's own) is left exactly as it started. Jobs that run side by side
should still take one thread each (:func:`deconav.sim.set_sim_threads`, ``sim_threads: 1``).
"""

from __future__ import annotations

import ctypes
import os
import sys
import threading
from collections.abc import MutableMapping
from typing import Any

import numba
from numba.np.ufunc import parallel as _numba_parallel

from deconav.errors import DecoNavError

#: The wait policy numba's OpenMP workers get unless the user chose one.
WAIT_POLICY = "PASSIVE"
#: ``applied["wait_policy"]`` when the runtime was loaded before deconav and is throttled.
THROTTLED = "throttled"
#: The OS name of the parked team's threads (15 characters at most).
THROTTLE_NAME = "deconav-omp"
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


class _DlInfo(ctypes.Structure):
    _fields_ = [
        ("dli_fname", ctypes.c_char_p),
        ("dli_fbase", ctypes.c_void_p),
        ("dli_sname", ctypes.c_char_p),
        ("dli_saddr", ctypes.c_void_p),
    ]


def loaded_openmp() -> str | None:
    """The file of the OpenMP runtime already in the process's global symbol scope (torch's
    libgomp once torch is imported), else None: the library whose ``GOMP_parallel`` numba's
    ``omppool`` would call, since the loader searches the global scope before omppool's own
    dependencies. Linux (glibc) only; None elsewhere."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        symbol = ctypes.CDLL(None).GOMP_parallel
        dladdr = ctypes.CDLL(None).dladdr
    except AttributeError:  # no OpenMP runtime loaded globally (or no dladdr)
        return None
    info = _DlInfo()
    dladdr.argtypes = [ctypes.c_void_p, ctypes.POINTER(_DlInfo)]
    if not dladdr(ctypes.cast(symbol, ctypes.c_void_p), ctypes.byref(info)) or not info.dli_fname:
        return None
    return os.fsdecode(info.dli_fname)


def _is_gnu_openmp(path: str) -> bool:
    """libgomp, not LLVM's or Intel's runtime (which export GOMP_* too, and kmp_* besides)."""
    return not hasattr(ctypes.CDLL(path), "kmp_set_blocktime")


# The parked throttle team: its thread, and the callback its members ran (kept alive with it).
_throttle: dict[str, Any] = {}


def _throttle_loaded_gomp(size: int, timeout: float = 60.0) -> int:
    """Start one OpenMP team of ``size`` threads in the globally loaded libgomp from a parked
    thread and keep it, asleep, for the life of the process; returns the team's size (libgomp
    may give fewer, e.g. under ``OMP_THREAD_LIMIT``; 0 if it has not started within ``timeout``
    seconds, which only costs the throttle). With more OpenMP threads than CPUs, libgomp's
    workers spin 100 times before they sleep instead of 300,000."""
    gomp = ctypes.CDLL(None)  # the global scope: the runtime numba's calls bound to
    gomp.GOMP_parallel.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_uint, ctypes.c_uint]
    gomp.GOMP_parallel.restype = None
    members: list[int] = []
    started = threading.Event()
    callback = ctypes.CFUNCTYPE(None, ctypes.c_void_p)(lambda _: members.append(1))

    def park() -> None:
        # Named for top -H and ps -L: the team's workers inherit the name of this thread.
        ctypes.CDLL(None).prctl(15, THROTTLE_NAME.encode())  # PR_SET_NAME
        gomp.GOMP_parallel(ctypes.cast(callback, ctypes.c_void_p), None, size, 0)
        started.set()
        threading.Event().wait()  # the team's host thread must live on, or its team ends

    thread = threading.Thread(target=park, name=THROTTLE_NAME, daemon=True)
    thread.start()
    _throttle.update(thread=thread, callback=callback)
    return len(members) if started.wait(timeout) else 0


def _cpus() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def _omp_num_threads(environ: MutableMapping[str, str]) -> int | None:
    """The first level of ``OMP_NUM_THREADS`` ("4" or "4,2") as a positive int, else None
    (OpenMP runtimes ignore a malformed value too)."""
    value = environ.get("OMP_NUM_THREADS", "").split(",")[0].strip()
    return int(value) if value.isdigit() and int(value) > 0 else None


def _start_pool(env: MutableMapping[str, str], set_wait: bool) -> None:
    """Start numba's pool, with the default wait policy in ``env`` while its layer loads."""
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


def configure_thread_pool(environ: MutableMapping[str, str] | None = None) -> dict[str, Any]:
    """Start numba's thread pool with deconav's defaults unless it runs already (see the module
    docstring for what and why). Idempotent.

    Args:
        environ: the process environment to read the user's settings from and to set the wait
            policy in while the pool starts (``os.environ``; another mapping only in tests).

    Returns what was applied: ``{"wait_policy": "PASSIVE" | "throttled" | None, "threads": ...,
    "runtime": ..., "throttle_team": ..., "runtime_threads": ...}``; ``runtime`` is the OpenMP
    runtime loaded before deconav (its file), ``throttle_team`` the size of the parked team,
    ``runtime_threads`` that runtime's thread count (torch's), restored after numba's pool
    started. None where the user's setting (or an already started pool, or a layer without
    OpenMP) was kept.
    """
    if applied:
        return applied
    env = os.environ if environ is None else environ
    result: dict[str, Any] = {"wait_policy": None, "threads": None, "runtime": None}
    result.update(throttle_team=None, runtime_threads=None)
    if not _numba_parallel._is_initialized:
        set_wait = not any(v in env for v in _USER_WAIT)
        runtime = loaded_openmp()
        # numba's pool start sets the count of a runtime it shares (torch's) to its own.
        keep = runtime is not None and "NUMBA_NUM_THREADS" not in env
        kept = ctypes.CDLL(None).omp_get_max_threads() if keep else None
        _start_pool(env, set_wait)
        result["runtime"] = runtime
        if kept is not None and numba.threading_layer() == "omp":
            ctypes.CDLL(None).omp_set_num_threads(kept)  # numba passes its count per call
            result["runtime_threads"] = kept
        if set_wait and numba.threading_layer() == "omp":
            if runtime is None:
                result["wait_policy"] = WAIT_POLICY
            elif _is_gnu_openmp(runtime) and _cpus() > 1:
                result["throttle_team"] = _throttle_loaded_gomp(_cpus())
                if result["throttle_team"] == _cpus():  # else libgomp's rule may not hold
                    result["wait_policy"] = THROTTLED
    omp = _omp_num_threads(env)
    if omp is not None and "NUMBA_NUM_THREADS" not in env:
        result["threads"] = min(omp, numba.config.NUMBA_NUM_THREADS)
        numba.set_num_threads(result["threads"])
    applied.update(result)
    return applied
