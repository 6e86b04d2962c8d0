"""The Gymnasium envs' check of the actions they are given: the right shape and whole numbers
for discrete actions, refused with a clear message instead of being reshaped or truncated.

A few array attribute reads and, for float discrete actions, one comparison: cheap next to a
step (tested against the step's time)."""

from __future__ import annotations

from typing import Any

import numpy as np


def checked_actions(actions: Any, discrete: bool, shape: tuple[int, ...]) -> np.ndarray:
    """``actions`` as an array of ``shape`` (``(n,)`` discrete, ``(n, 2)`` continuous), or a
    ``ValueError`` saying what is wrong. Range checks (indices, NaN) are the core's."""
    a = np.asarray(actions)
    if a.shape != shape:
        kind = "action indices" if discrete else "(v, w) pairs"
        raise ValueError(f"action: expected shape {shape} ({kind}), got shape {a.shape}")
    kind = a.dtype.kind
    if discrete:
        if kind == "f":
            fractional = a[(a != np.floor(a)) & np.isfinite(a)]  # NaN is the core's to report
            if fractional.size:
                raise ValueError(
                    f"action {fractional[0]}: discrete actions are whole numbers (indices)"
                )
        elif kind not in "iu":
            raise ValueError(f"action: expected integer action indices, got dtype {a.dtype}")
    elif kind not in "iuf":
        raise ValueError(f"action: expected numbers in [-1, 1], got dtype {a.dtype}")
    return a
