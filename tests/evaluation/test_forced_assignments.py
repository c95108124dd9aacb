"""The metrics skip the solver only where the solver has no choice: the same pairs, in the same order.

HOTA and CLEAR call the assignment solver once per frame; most frames' overlaps already form a matching.
Random small frames — many empty, many with ties and zero similarities — must give exactly what
``scipy.optimize.linear_sum_assignment`` gives.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from framework.assignment import forced_pairs
from framework.evaluation.metrics.clear import match_frame
from framework.evaluation.metrics.hota import _hota_matches

EPS = np.finfo(float).eps


def _frames(n: int = 5000, seed: int = 0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        g, k = rng.integers(0, 6, 2)
        sim = np.where(rng.random((g, k)) < 0.3, rng.random((g, k)), 0.0)
        if rng.random() < 0.3:
            sim = np.round(sim, 1)  # ties
        alignment = np.where(rng.random((g, k)) < 0.9, rng.random((g, k)), 0.0)
        yield rng, sim, alignment


def test_hota_matches_are_the_solvers():
    forced = 0
    for _, sim, alignment in _frames():
        score = alignment * sim
        got, want = _hota_matches(score, sim), linear_sum_assignment(-score)
        assert all(np.array_equal(a, b) for a, b in zip(got, want, strict=True))
        forced += forced_pairs(score > 0) is not None
    assert forced > 1000  # the shortcut is taken, not only the fallback


def test_clear_matches_are_the_solvers():
    for rng, sim, _ in _frames(seed=1):
        g, k = sim.shape
        previous, trk = rng.integers(-1, max(k, 1), g), np.arange(k)
        rows, cols = match_frame(previous, trk, sim, 0.5)
        score = 1000.0 * (previous[:, None] == trk[None, :]) + sim
        score[sim < 0.5 - EPS] = 0.0
        r, c = linear_sum_assignment(-score)
        kept = score[r, c] > EPS
        assert np.array_equal(rows, r[kept]) and np.array_equal(cols, c[kept])


def test_forced_pairs_refuses_a_conflict():
    assert forced_pairs(np.array([[True, True], [False, False]])) is None
    assert forced_pairs(np.array([[True, False], [True, False]])) is None
    rows, cols = forced_pairs(np.array([[False, True], [True, False]]))
    assert rows.tolist() == [0, 1] and cols.tolist() == [1, 0]
