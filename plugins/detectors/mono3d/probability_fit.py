"""The score → probability mapping of ``mono3d``: a logistic fit of "matched" on logit(score) (scenes 10–20).

Why logit(score): p = sigmoid(a·logit(s) + b) is monotone for a > 0 and, on scenes 10–20, beats the
alternative logistic in the raw score by leave-one-sequence-out log loss (:func:`fit_probability`
reports both). The fit itself is Newton's method on the likelihood; :func:`reliability` tabulates
how well the shipped mapping's probabilities match the observed matched fraction.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from plugins.detectors.mono3d.calibration_data import MatchedDetections
from plugins.detectors.mono3d.detector import logit_feature

FloatArray = NDArray[np.float64]


def _logistic_fit(feature: FloatArray, target: NDArray[np.bool_]) -> tuple[float, float]:
    """Maximum-likelihood logistic regression target ~ sigmoid(a·feature + b) (Newton's method)."""
    x = np.column_stack([feature, np.ones_like(feature)])
    y = target.astype(np.float64)
    w = np.zeros(2)
    for _ in range(100):
        p = 1.0 / (1.0 + np.exp(-(x @ w)))
        grad = x.T @ (y - p)
        hess = (x * (p * (1 - p))[:, None]).T @ x + 1e-9 * np.eye(2)
        step = np.linalg.solve(hess, grad)
        w += step
        if np.max(np.abs(step)) < 1e-10:
            break
    return float(w[0]), float(w[1])


def log_loss(p: FloatArray, target: NDArray[np.bool_]) -> float:
    """Mean negative log-likelihood [nats] of binary ``target`` under probabilities ``p``."""
    p = np.clip(p, 1e-12, 1 - 1e-12)
    return float(-np.mean(np.where(target, np.log(p), np.log1p(-p))))


def fit_probability(data: MatchedDetections) -> dict[str, float]:
    """Slope and intercept of p = sigmoid(a·logit(s) + b), plus fit-quality numbers.

    Also the leave-one-sequence-out log loss of that form and of the alternative sigmoid(a·s + b),
    and of the constant base rate, so the choice of form rests on scenes 10–20 alone.
    """
    use = ~data.ignored
    s, y, seq = data.score[use], data.positive[use], data.sequence[use]
    features = {"logit": logit_feature(s), "linear": s}
    slope, intercept = _logistic_fit(features["logit"], y)
    out = {"probability_slope": slope, "probability_intercept": intercept, "n": float(len(s)),
           "positive_rate": float(y.mean()), "ignored": float(data.ignored.sum())}
    for name, feat in features.items():
        losses = []
        for held in np.unique(seq):
            train, test = seq != held, seq == held
            a, b = _logistic_fit(feat[train], y[train])
            losses.append(log_loss(1 / (1 + np.exp(-(a * feat[test] + b))), y[test]) * test.sum())
        out[f"loso_log_loss_{name}"] = float(np.sum(losses) / len(s))
    base = []
    for held in np.unique(seq):
        base.append(log_loss(np.full(int((seq == held).sum()), y[seq != held].mean()), y[seq == held])
                    * (seq == held).sum())
    out["loso_log_loss_constant"] = float(np.sum(base) / len(s))
    return out


def reliability(p: FloatArray, target: NDArray[np.bool_], edges: Sequence[float] = (0, .5, .8, .9, .95, .98, 1.0)
                ) -> list[tuple[float, float, int, float, float]]:
    """Rows (p_lo, p_hi, n, mean predicted p, observed matched fraction) of a reliability table."""
    rows = []
    for lo, hi in itertools.pairwise(edges):
        sel = (p >= lo) & ((p < hi) if hi < 1 else (p <= hi))
        n = int(sel.sum())
        rows.append((lo, hi, n, float(p[sel].mean()) if n else math.nan, float(target[sel].mean()) if n else math.nan))
    return rows
