# ruff: noqa: NPY002 -- numpy's legacy global generator is what these tests watch
"""The rliable aggregates of the reproduction report: hand-computed values, and the same intervals
every time the same results are read."""

from __future__ import annotations

import numpy as np
import pytest

from deconav.evaluation.aggregate import (
    iqm_and_mean,
    probability_of_improvement,
    score_matrix,
    verdict,
)


def test_iqm_and_mean_by_hand():
    # One task, 8 runs: the IQM is the mean of the middle half (0, 1, 1, 1), the mean 14 / 8.
    x = np.array([[10.0], [0.0], [1.0], [0.0], [1.0], [0.0], [1.0], [1.0]])
    iqm, mean = iqm_and_mean({"x": x}, reps=500)["x"]
    assert iqm.value == pytest.approx(0.75)
    assert mean.value == pytest.approx(1.75)
    assert iqm.low <= iqm.value <= iqm.high and mean.low <= mean.value <= mean.high


def test_probability_of_improvement_by_hand():
    better = score_matrix({"a": [0.9, 0.8, 0.95], "b": [0.7, 0.75, 0.8]})
    worse = score_matrix({"a": [0.1, 0.2, 0.15], "b": [0.3, 0.25, 0.2]})
    p = probability_of_improvement(better, worse, reps=500)
    assert p.value == pytest.approx(1.0) and verdict(p) is True
    tie = probability_of_improvement(worse, worse.copy(), reps=500)
    assert tie.value == pytest.approx(0.5) and verdict(tie) is None  # ties count half


def test_intervals_are_the_same_every_time_and_leave_numpy_alone():
    """rliable resamples with numpy's global generator whatever its random_state says."""
    rng = np.random.default_rng(0)
    scores = {"a": rng.random((6, 2)), "b": rng.random((6, 2))}
    np.random.seed(123)
    before = np.random.get_state()[1].copy()
    first = iqm_and_mean(scores, reps=300)
    assert np.array_equal(np.random.get_state()[1], before)  # the caller's stream untouched
    np.random.random(10)  # whatever the global generator did in between
    assert iqm_and_mean(scores, reps=300) == first
    x, y = scores["a"], scores["b"]
    assert probability_of_improvement(x, y, reps=300) == probability_of_improvement(x, y, reps=300)
    assert iqm_and_mean(scores, reps=300, seed=1) != first  # the seed is what decides
