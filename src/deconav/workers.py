"""Worker processes for work that splits by episode (DAgger collection, one-by-one evaluation)."""

from __future__ import annotations

import ctypes
import signal
import sys
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from typing import Any


def process_pool(
    workers: int, initializer: Callable[..., None] | None = None, initargs: tuple = ()
) -> ProcessPoolExecutor:
    """``workers`` fresh (spawned) processes that end with their parent.

    Each runs ``initializer(*initargs)`` once before its first task, and steps its simulators on
    one thread: the processes already share the cores, and numba's spinning pool in each would
    make them fight over them (see :func:`deconav.sim.set_sim_threads`).
    """
    return ProcessPoolExecutor(
        workers,
        mp_context=get_context("spawn"),
        initializer=_start_worker,
        initargs=(initializer, initargs),
    )


def _start_worker(initializer: Callable[..., None] | None, initargs: tuple[Any, ...]) -> None:
    # A killed parent runs no ``finally``, and its idle workers would otherwise wait for work
    # forever: ask Linux to end this process when the parent dies.
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    from deconav.sim import set_sim_threads

    set_sim_threads(1)
    if initializer is not None:
        initializer(*initargs)
