"""Process settings for training and running small networks on a CPU."""

from __future__ import annotations

import ctypes
import ctypes.util

import torch

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt parameters (malloc.h)
_heap_configured = False


def keep_freed_memory(mmap_threshold: int = 32 << 20, trim_threshold: int = 256 << 20) -> bool:
    """Serve tensors of up to 32 MiB from the heap and keep freed memory for reuse (glibc only).

    By default glibc maps allocations above its (adaptive) threshold fresh from the kernel and
    returns them on free, so every 2048 x 128 activation of a PPO update (1 MiB) is new memory
    that faults its pages in again: 7-10 % of a minibatch step (12.5 against 13.5-14.0 ms,
    2026-12-17, AMD EPYC Zen 3). Returns whether the setting took (False off glibc).
    """
    global _heap_configured
    if _heap_configured:
        return True
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name)
        ok = libc.mallopt(_M_MMAP_THRESHOLD, mmap_threshold) == 1
        ok = ok and libc.mallopt(_M_TRIM_THRESHOLD, trim_threshold) == 1
    except (OSError, AttributeError):  # not glibc (macOS, musl): leave the allocator alone
        return False
    _heap_configured = ok
    return ok


def configure_small_networks() -> None:
    """One torch thread (faster and steadier for 128-wide layers here) and the heap setting."""
    torch.set_num_threads(1)
    keep_freed_memory()
