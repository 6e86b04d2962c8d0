"""Scores over runs and scenarios, with rliable (Agarwal et al., NeurIPS 2021).

A handful of seeds per scenario cannot carry a claim on its own; pooled over scenarios, the
interquartile mean (IQM: the mean of the middle 50 % of all run scores) is robust to one diverging
seed and less noisy than the median, and the probability of improvement P(X > Y) (how often a run
of X beats a run of Y, on the same scenario) says whether one method is better without
thresholds. Every estimate carries a stratified-bootstrap 95 % interval (runs resampled within
each scenario), as rliable computes it.

A score matrix is ``(runs, tasks)``: one row per seed, one column per scenario.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np


def _rliable():
    try:
        from rliable import library, metrics
    except ImportError as e:  # a dependency of deconav; say how to get it back
        raise ImportError(
            "rliable is needed for aggregate scores: pip install 'rliable>=1.2' 'pandas<3'"
        ) from e
    return library, metrics


def _estimates(library, scores, func, reps: int, seed: int):
    # rliable's StratifiedBootstrap resamples with numpy's global generator (np.random.choice),
    # whatever random_state says (rliable 1.2 with arch 7): seed that one too, then restore it,
    # or every report rebuilt from the same results has different intervals.
    state = np.random.get_state()  # noqa: NPY002 (the global generator is the point)
    np.random.seed(seed)  # noqa: NPY002
    try:
        with warnings.catch_warnings():  # arch's notice that it will drop RandomState
            warnings.simplefilter("ignore", FutureWarning)
            return library.get_interval_estimates(
                scores, func, reps=reps, random_state=np.random.RandomState(seed)
            )
    finally:
        np.random.set_state(state)  # noqa: NPY002


@dataclass(frozen=True)
class Estimate:
    """A point estimate with its 95 % stratified-bootstrap interval."""

    value: float
    low: float
    high: float


def score_matrix(per_task: dict[str, list[float]]) -> np.ndarray:
    """``(runs, tasks)`` matrix from one list of run scores per task (equal lengths)."""
    columns = list(per_task.values())
    if not columns or len({len(c) for c in columns}) != 1 or not columns[0]:
        raise ValueError("every task needs the same, non-zero number of runs")
    return np.asarray(columns, dtype=float).T


def iqm_and_mean(
    scores: dict[str, np.ndarray], reps: int = 2000, seed: int = 0
) -> dict[str, tuple[Estimate, Estimate]]:
    """IQM and mean of each method's score matrix, each with its 95 % interval."""
    library, metrics = _rliable()

    def both(x: np.ndarray) -> np.ndarray:
        return np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x)])

    point, interval = _estimates(library, scores, both, reps, seed)
    return {
        name: (
            Estimate(float(point[name][0]), *map(float, interval[name][:, 0])),
            Estimate(float(point[name][1]), *map(float, interval[name][:, 1])),
        )
        for name in scores
    }


def probability_of_improvement(
    x: np.ndarray, y: np.ndarray, reps: int = 2000, seed: int = 0
) -> Estimate:
    """P(a run of X scores higher than a run of Y on the same task), ties counting half,
    averaged over tasks, with its 95 % interval."""
    library, metrics = _rliable()
    point, interval = _estimates(
        library, {"x,y": (x, y)}, metrics.probability_of_improvement, reps, seed
    )
    return Estimate(float(point["x,y"]), *map(float, interval["x,y"][:, 0]))


def verdict(p: Estimate) -> bool | None:
    """True when the interval of P(X > Y) lies above 1/2, False below it, None when it
    straddles 1/2 (the runs cannot tell)."""
    if p.low > 0.5:
        return True
    if p.high < 0.5:
        return False
    return None
