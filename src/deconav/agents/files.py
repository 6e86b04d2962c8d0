"""Where a run keeps its policy. No torch here: commands that only run planners start without it
(importing torch is most of a new process's start-up)."""

from __future__ import annotations

from pathlib import Path


def model_path(path: str | Path) -> Path:
    """``path`` itself if it is a file, else ``path/model.pt`` (a run directory)."""
    path = Path(path)
    return path / "model.pt" if path.is_dir() else path


def is_model(path: str | Path) -> bool:
    """Whether ``path`` names a model file or a run directory holding one."""
    return model_path(path).is_file()
