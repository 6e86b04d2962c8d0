"""Atomic checkpoint files, loaded with ``torch.load(..., weights_only=True)``.

A checkpoint is a dict of tensors and plain values only (no pickled objects), so loading one
never runs code. NumPy arrays are stored as tensors (``uint64`` as ``int64`` bit patterns).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from deconav.agents.files import check_model_file
from deconav.errors import DecoNavError

#: Written into every file; a file with another format is refused.
CHECKPOINT_FORMAT = "deconav-ppo-checkpoint/1"
MODEL_FORMAT = "deconav-ppo-model/1"
#: The DDPG actor's model file (:mod:`deconav.agents.ddpg`; read without SB3).
DDPG_MODEL_FORMAT = "deconav-ddpg-model/1"


def save_atomic(obj: dict[str, Any], path: str | Path) -> None:
    """Write ``obj`` to ``path`` via a temporary file and a rename (never a half-written file).

    A failed write (disk full, no permission, ...) is one :class:`DecoNavError` line; the file
    previously at ``path``, if any, stays as it was."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    except OSError as exc:
        raise DecoNavError(f"{path}: cannot write ({exc.strerror or exc})") from None
    try:
        with os.fdopen(fd, "wb") as f:
            sink = _Sink(f)
            try:
                torch.save(obj, sink)
            except RuntimeError:  # torch's writer reports a failed write as a RuntimeError
                if sink.error is not None:
                    raise sink.error from None
                raise
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        kept = "the previous file is kept" if path.exists() else "nothing was written"
        raise DecoNavError(f"{path}: cannot write ({exc.strerror or exc}); {kept}") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


class _Sink:
    """A file's ``write`` that keeps the OSError it raised (torch.save replaces it)."""

    def __init__(self, f):
        self._f = f
        self.error: OSError | None = None

    def write(self, data) -> int:
        try:
            return self._f.write(data)
        except OSError as exc:
            self.error = exc
            raise

    def flush(self) -> None:
        self._f.flush()


def load(path: str | Path, expected_format: str) -> dict[str, Any]:
    """Load a file written by :func:`save_atomic`, refusing anything corrupt or of another kind."""
    path = Path(path)
    if not path.is_file():
        raise DecoNavError(f"{path}: no such checkpoint file")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for truncated or foreign files
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise DecoNavError(f"{path}: not a readable checkpoint ({first[:120]})") from None
    if not isinstance(obj, dict) or obj.get("format") != expected_format:
        found = obj.get("format") if isinstance(obj, dict) else type(obj).__name__
        raise DecoNavError(f"{path}: format: expected {expected_format!r}, found {found!r}")
    return obj


def load_resume(out: str | Path, expected_format: str, scenario: str) -> dict[str, Any]:
    """The checkpoint of the run in ``out`` to resume, refusing one trained on another scenario."""
    path = Path(out) / "checkpoint.pt"
    state = load(path, expected_format)
    if state["scenario"] != scenario:
        raise DecoNavError(
            f"{path}: scenario: the run trained on {state['scenario']!r}, not {scenario!r}"
        )
    return state


def arrays_to_tensors(arrays: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
    out = {}
    for k, v in arrays.items():
        v = np.ascontiguousarray(v)
        out[k] = torch.from_numpy(v.view(np.int64) if v.dtype == np.uint64 else v.copy())
    return out


def tensors_to_arrays(tensors: dict[str, torch.Tensor]) -> dict[str, np.ndarray]:
    return {k: v.numpy() for k, v in tensors.items()}


def load_weights(
    agent: torch.nn.Module, path: str | Path, obs_dim: int, num_actions: int, field: str
) -> None:
    """Load the networks of a saved PPO-family model (a file or a run directory's ``model.pt``)
    into ``agent``, refusing one of other observations, actions or networks (``field`` names the
    setting in the error)."""
    file = Path(path)
    file = file / "model.pt" if file.is_dir() else file
    saved = load(file, MODEL_FORMAT)
    check_model_file(file)  # every key there, sizes sane, weights finite
    if (int(saved["obs_dim"]), int(saved["num_actions"])) != (obs_dim, num_actions):
        raise DecoNavError(
            f"{file}: {field}: the model reads {saved['obs_dim']} values and has "
            f"{saved['num_actions']} actions, this run {obs_dim} and {num_actions} "
            "(same beams, path_hint, map_pose, obstacle_tracks, action_lookahead, "
            "lookahead_turnback, frame_stack and action_type?)"
        )
    try:
        agent.load_state_dict(saved["model"])
    except RuntimeError as exc:
        first = str(exc).splitlines()[0]
        raise DecoNavError(f"{file}: {field}: networks differ from this run's ({first})") from None
