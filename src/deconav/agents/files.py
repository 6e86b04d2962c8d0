"""Where a run keeps its policy, and the check of a model file before it drives. No torch at
import time: commands that only run planners start without it (importing torch is most of a new
process's start-up)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from deconav.errors import DecoNavError

MODEL_FORMATS = {
    "deconav-ppo-model/1": ("scenario", "config", "obs_dim", "num_actions", "model"),
    "deconav-ddpg-model/1": ("scenario", "config", "obs_dim", "action_dim", "model"),
}
"""The model file formats, with the keys each must hold."""

MAX_OBS_DIM = 1_000_000
"""Largest observation a model may claim (a 4096-beam scan stacked 200 frames deep is 0.8 M)."""


def model_path(path: str | Path) -> Path:
    """``path`` itself if it is a file, else ``path/model.pt`` (a run directory)."""
    path = Path(path)
    return path / "model.pt" if path.is_dir() else path


def is_model(path: str | Path) -> bool:
    """Whether ``path`` names a model file or a run directory holding one."""
    return model_path(path).is_file()


def looks_like_path(name: str) -> bool:
    """Whether a controller name was meant as a file or directory (not a controller's name)."""
    return "/" in name or name.endswith((".pt", ".pth")) or Path(name).exists()


def missing_model_problem(name: str) -> str:
    """Why ``name``, meant as a model file or run directory, is not one."""
    path = Path(name)
    if path.is_dir():
        return f"{name}: no model.pt in this directory (is it a run directory?)"
    return f"{name}: no such model file or run directory"


def check_model_file(path: str | Path) -> dict[str, Any]:
    """The contents of a model file (or a run directory's ``model.pt``), refused with one line
    if it is not a complete, finite deconav model: unreadable or corrupt, of another format,
    missing a key (``model``, ``config``, ...), of nonsensical sizes, or with NaN or infinite
    weights (a diverged run). Loaded with ``weights_only=True``: loading never runs code."""
    import torch

    file = model_path(path)
    if not file.is_file():
        raise DecoNavError(missing_model_problem(str(path)))
    try:
        saved = torch.load(file, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for truncated or foreign files
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise DecoNavError(f"{file}: not a readable model file ({first[:120]})") from None
    found = saved.get("format") if isinstance(saved, dict) else type(saved).__name__
    if found not in MODEL_FORMATS:
        raise DecoNavError(
            f"{file}: format: expected one of {', '.join(MODEL_FORMATS)}, found {found!r}"
        )
    for key in MODEL_FORMATS[found]:
        if key not in saved:
            raise DecoNavError(f"{file}: {key}: missing; the file is not a complete model")
    if not isinstance(saved["config"], dict):
        raise DecoNavError(f"{file}: config: expected a mapping of hyperparameters")
    if not isinstance(saved["scenario"], str):
        raise DecoNavError(f"{file}: scenario: expected a scenario name or path")
    for key in ("obs_dim", "num_actions", "action_dim"):
        value = saved.get(key, 1)
        ok = isinstance(value, int) and not isinstance(value, bool)
        if not (ok and 1 <= value <= MAX_OBS_DIM):
            raise DecoNavError(f"{file}: {key}: expected a positive size, got {value!r}")
    _check_weights(saved["model"], file)
    return saved


def _check_weights(state: Any, file: Path) -> None:
    import torch

    if not isinstance(state, dict) or not state:
        raise DecoNavError(f"{file}: model: expected the networks' weights (a state dict)")
    for name, tensor in state.items():
        if not isinstance(tensor, torch.Tensor):
            raise DecoNavError(f"{file}: model.{name}: expected a tensor of weights")
        if tensor.is_floating_point() and not bool(torch.isfinite(tensor).all()):
            bad = int((~torch.isfinite(tensor)).sum())
            raise DecoNavError(
                f"{file}: model.{name}: {bad} of {tensor.numel()} weights are NaN or infinite "
                "(the run diverged); use an earlier checkpoint or retrain"
            )
