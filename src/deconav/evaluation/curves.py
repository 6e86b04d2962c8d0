"""Learning curves over seeds: read runs' ``metrics.csv``, align them, mean and 95 % band.

Runs log at their own steps; each curve is interpolated onto a shared grid of steps no run has
passed the end of. The band is a bootstrap 95 % interval of the mean over seeds (percentile
method, as ``stats.bootstrap_mean_ci``); with fewer than 3 seeds it is the min-max range. A seed
that diverges is kept in the mean and visible in the band, never dropped.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from deconav.errors import DecoNavError


def read_series(run: str | Path, column: str) -> tuple[np.ndarray, np.ndarray]:
    """``(steps, values)`` of one ``metrics.csv`` column, rows where it is logged."""
    path = Path(run) / "metrics.csv"
    if not path.is_file():
        raise DecoNavError(f"{path}: missing (did the run finish?)")
    steps, values = [], []
    with path.open(newline="") as f:
        for row in csv.DictReader(f):
            v = row.get(column, "")
            if v not in ("", None) and not math.isnan(float(v)):
                steps.append(float(row["global_step"]))
                values.append(float(v))
    return np.asarray(steps), np.asarray(values)


@dataclass
class Curve:
    """A metric over training steps, aggregated over seeds."""

    steps: np.ndarray
    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray
    per_seed: np.ndarray
    """``(seeds, len(steps))``."""

    @property
    def final(self) -> float:
        return float(self.mean[-1]) if len(self.mean) else float("nan")


def aggregate(
    runs: list[str | Path], column: str, points: int = 60, smooth: int = 1, seed: int = 0
) -> Curve | None:
    """Mean and 95 % band of ``column`` over ``runs`` (None if no run logged it)."""
    series = [read_series(r, column) for r in runs]
    series = [(s, v) for s, v in series if len(s)]
    if not series:
        return None
    end = min(s[-1] for s, _ in series)
    start = max(s[0] for s, _ in series)
    grid = np.linspace(start, end, points) if end > start else np.array([end])
    rows = []
    for s, v in series:
        if smooth > 1:  # running mean over `smooth` logged points (training curves are noisy)
            kernel = np.ones(min(smooth, len(v))) / min(smooth, len(v))
            v = np.convolve(np.pad(v, (len(kernel) - 1, 0), mode="edge"), kernel, "valid")
        rows.append(np.interp(grid, s, v))
    per_seed = np.asarray(rows)
    mean = per_seed.mean(axis=0)
    if len(per_seed) >= 3:
        rng = np.random.default_rng(seed)
        idx = rng.integers(0, len(per_seed), (2000, len(per_seed)))
        boots = per_seed[idx].mean(axis=1)
        low, high = np.percentile(boots, [2.5, 97.5], axis=0)
    else:
        low, high = per_seed.min(axis=0), per_seed.max(axis=0)
    return Curve(grid, mean, low, high, per_seed)


def plot_curves(
    ax, curves: dict[str, Curve | None], ylabel: str, percent: bool = False, refs=None
) -> None:
    """Draw each curve (mean line, band) on ``ax``; ``refs`` are labelled horizontal lines."""
    scale = 100.0 if percent else 1.0
    for label, c in curves.items():
        if c is None:
            continue
        (line,) = ax.plot(c.steps, scale * c.mean, label=f"{label} (n={len(c.per_seed)})")
        ax.fill_between(c.steps, scale * c.low, scale * c.high, color=line.get_color(), alpha=0.2)
    styles = ("--", ":", "-.", (0, (5, 1, 1, 1)), (0, (1, 3)))
    for k, (label, value) in enumerate((refs or {}).items()):
        if value is not None and math.isfinite(value):
            ax.axhline(scale * value, ls=styles[k % len(styles)], lw=1.2, color="0.35",
                       label=f"{label}: {scale * value:.3g}{' %' if percent else ''}")  # fmt: skip
    ax.set_xlabel("environment steps")
    ax.set_ylabel(ylabel + (" (%)" if percent else ""))
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)
