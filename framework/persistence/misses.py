"""Missed-detection streaks of scored ground truth, and the two-state Markov chain they fit.

The paper's thesis is that detector failures *persist*: an object missed now is likely missed
next frame too, so a tracker that treats misses as independent deletes tracks it should keep.
This module measures that on the indicator "scored GT object detected in this frame", per object
and per run of consecutive scored frames (a *segment*; a frame where the object is not scored —
unlabelled, too truncated, too occluded, too small — ends the segment, because its miss says
nothing about the detector).

Everything is computed from per-object *counts* (observations, misses, the four transition counts,
streaks), so the bootstrap over objects is one matrix product (weights × counts) rather than a
Python loop over resamples, and every statistic is a vectorised function of the counts.

Two tests of "misses are more persistent than independent ones", both one-sided:

* **permutation (primary)**: shuffle each segment's indicator in time and count miss→miss pairs
  (the Wald–Wolfowitz runs statistic). The shuffle keeps every object's own miss count, so an
  object that is simply hard (far, occluded) all along does not pass for persistence; only
  clustering *in time* does. The p-value is exact up to Monte-Carlo error, (1 + #{≥ obs}) / (1 + B).
* **likelihood ratio (secondary)**: two-state Markov chain (p11, p01) against an i.i.d. Bernoulli
  chain over the same transitions, signed root z = sign(p11 − p01)·√LR, p = 1 − Φ(z). It pools all
  objects, so it counts between-object heterogeneity as persistence, and its χ²₁ calibration
  assumes independent transitions; it is reported because it is the textbook test of the fit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.special import xlogy
from scipy.stats import norm

#: Columns of the per-object count matrix (:func:`object_counts`).
COUNT_FIELDS = ("n_obs", "n_miss", "n11", "n10", "n01", "n00", "n_segments", "n_streaks",
                "n_interior_streaks", "interior_miss_frames")
_C = {name: i for i, name in enumerate(COUNT_FIELDS)}


@dataclass(frozen=True)
class Segments:
    """Detected/missed indicators of every segment, concatenated in (object, frame) order.

    Attributes
    ----------
    detected : ``(N,)`` True where the scored object was detected
    segment : ``(N,)`` segment index, non-decreasing (0 .. n_segments − 1)
    obj : ``(N,)`` object index (0 .. n_objects − 1), constant within a segment
    n_objects : number of objects
    """

    detected: NDArray[np.bool_]
    segment: NDArray[np.int64]
    obj: NDArray[np.int64]
    n_objects: int

    @property
    def n_segments(self) -> int:
        """Number of segments."""
        return int(self.segment[-1]) + 1 if len(self.segment) else 0

    @property
    def same_segment(self) -> NDArray[np.bool_]:
        """``(N − 1,)`` True where observations i and i + 1 are consecutive frames of one segment."""
        return self.segment[1:] == self.segment[:-1]


def build_segments(obj: NDArray, frame: NDArray, detected: NDArray) -> Segments:
    """Split each object's scored observations into runs of consecutive frames.

    ``obj`` is any integer key of the object (e.g. a scene-unique GT track index), one row per
    (frame, scored object). A gap in the frames of one object starts a new segment, so a
    transition is only ever counted between adjacent frames.
    """
    obj, frame, detected = np.asarray(obj, np.int64), np.asarray(frame, np.int64), np.asarray(detected, bool)
    order = np.lexsort((frame, obj))
    obj, frame, detected = obj[order], frame[order], detected[order]
    _, obj_index = np.unique(obj, return_inverse=True)
    new = np.ones(len(obj), bool)
    new[1:] = (obj[1:] != obj[:-1]) | (frame[1:] != frame[:-1] + 1)
    segment = np.cumsum(new) - 1
    return Segments(detected, segment.astype(np.int64), obj_index.astype(np.int64),
                    int(obj_index.max()) + 1 if len(obj) else 0)


@dataclass(frozen=True)
class Runs:
    """Maximal runs of equal indicator values within segments.

    Attributes
    ----------
    length : ``(R,)`` run lengths
    value : ``(R,)`` the runs' indicator value (False = a miss streak)
    segment, obj : ``(R,)`` owning segment and object
    interior : ``(R,)`` True when the run touches neither end of its segment (its length is not
        truncated by the segment boundary)
    """

    length: NDArray[np.int64]
    value: NDArray[np.bool_]
    segment: NDArray[np.int64]
    obj: NDArray[np.int64]
    interior: NDArray[np.bool_]


def runs(segments: Segments) -> Runs:
    """Run-length encode the indicator of every segment at once (vectorised, no loop over runs)."""
    v, seg = segments.detected, segments.segment
    n = len(v)
    if n == 0:
        empty = np.zeros(0, np.int64)
        return Runs(empty, np.zeros(0, bool), empty, empty, np.zeros(0, bool))
    start = np.ones(n, bool)
    start[1:] = (seg[1:] != seg[:-1]) | (v[1:] != v[:-1])
    starts = np.flatnonzero(start)
    ends = np.append(starts[1:], n)  # exclusive
    seg_start = np.ones(n, bool)
    seg_start[1:] = seg[1:] != seg[:-1]
    seg_end = np.ones(n, bool)
    seg_end[:-1] = seg[1:] != seg[:-1]
    interior = ~seg_start[starts] & ~seg_end[ends - 1]
    return Runs((ends - starts).astype(np.int64), v[starts], seg[starts], segments.obj[starts], interior)


def miss_runs(detected: NDArray) -> NDArray[np.int64]:
    """Lengths of the runs of misses (False) in one indicator sequence, in order."""
    detected = np.asarray(detected, bool)
    seg = build_segments(np.zeros(len(detected)), np.arange(len(detected)), detected)
    r = runs(seg)
    return r.length[~r.value]


def object_counts(segments: Segments) -> NDArray[np.float64]:
    """``(n_objects, len(COUNT_FIELDS))`` sufficient statistics of each object.

    Every statistic of :func:`miss_statistics` is a function of column sums of this matrix, which
    is what makes the object bootstrap a matrix product.
    """
    v, obj, k = segments.detected, segments.obj, segments.n_objects
    out = np.zeros((k, len(COUNT_FIELDS)))
    if len(v) == 0:
        return out
    out[:, _C["n_obs"]] = np.bincount(obj, minlength=k)
    out[:, _C["n_miss"]] = np.bincount(obj, weights=~v, minlength=k)
    same = segments.same_segment
    a, b, pair_obj = v[:-1][same], v[1:][same], obj[:-1][same]
    for name, mask in (("n11", a & b), ("n10", a & ~b), ("n01", ~a & b), ("n00", ~a & ~b)):
        out[:, _C[name]] = np.bincount(pair_obj, weights=mask, minlength=k)
    first_of_segment = np.ones(len(v), bool)
    first_of_segment[1:] = ~same
    out[:, _C["n_segments"]] = np.bincount(obj, weights=first_of_segment, minlength=k)
    r = runs(segments)
    miss = ~r.value
    out[:, _C["n_streaks"]] = np.bincount(r.obj, weights=miss, minlength=k)
    out[:, _C["n_interior_streaks"]] = np.bincount(r.obj, weights=miss & r.interior, minlength=k)
    out[:, _C["interior_miss_frames"]] = np.bincount(r.obj, weights=np.where(miss & r.interior, r.length, 0),
                                                     minlength=k)
    return out


def _div(a: NDArray, b: NDArray) -> NDArray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(b != 0, a / np.where(b != 0, b, 1), np.nan)


def miss_statistics(counts: NDArray) -> dict[str, NDArray]:
    """Miss and Markov-chain statistics from summed counts ``(..., len(COUNT_FIELDS))``.

    Vectorised over the leading axes, so a ``(B, K)`` matrix of bootstrap counts gives ``(B,)``
    arrays. With x = 1 for a detection, the pooled lag-1 autocorrelation over within-segment pairs
    (x_t, x_{t+1}) is a function of the transition counts alone; for a two-state chain it equals
    p11 − p01, the chain's second eigenvalue, which is why its half-life is ln 0.5 / ln(p11 − p01).
    """
    c = np.asarray(counts, np.float64)
    g = {name: c[..., i] for i, name in enumerate(COUNT_FIELDS)}
    n11, n10, n01, n00 = g["n11"], g["n10"], g["n01"], g["n00"]
    n_pairs = n11 + n10 + n01 + n00
    q = _div(g["n_miss"], g["n_obs"])
    p11 = _div(n11, n11 + n10)
    p01 = _div(n01, n01 + n00)
    a = 1.0 - p11 + p01
    first_hit, second_hit = n11 + n10, n11 + n01
    with np.errstate(divide="ignore", invalid="ignore"):
        den = np.sqrt(first_hit * (n_pairs - first_hit) * second_hit * (n_pairs - second_hit))
        autocorr = _div(n_pairs * n11 - first_hit * second_hit, den)
        lam = p11 - p01
        corr_half_life = np.where((lam > 0) & (lam < 1), np.log(0.5) / np.log(np.where(lam > 0, lam, 0.5)), np.nan)
        stay = 1.0 - p01  # P(miss | miss): a miss streak goes on
        miss_half_life = np.where((stay > 0) & (stay < 1), np.log(0.5) / np.log(np.where(stay > 0, stay, 0.5)),
                                  np.where(stay <= 0, 0.0, np.where(np.isnan(stay), np.nan, np.inf)))
    expected_streaks = q * g["n_segments"] + q * (1 - q) * n_pairs
    return {
        "n_obs": g["n_obs"], "n_miss": g["n_miss"], "n_pairs": n_pairs, "n_streaks": g["n_streaks"],
        "miss_rate": q,
        "mean_streak": _div(g["n_miss"], g["n_streaks"]),
        "geometric_mean_streak": _div(np.ones_like(q), 1.0 - q),
        "mean_interior_streak": _div(g["interior_miss_frames"], g["n_interior_streaks"]),
        "expected_streaks_independent": expected_streaks,
        "independent_mean_streak_finite": _div(g["n_miss"], expected_streaks),
        "streak_ratio": _div(g["n_miss"], g["n_streaks"]) * (1.0 - q),
        "autocorrelation": autocorr,
        "p11": p11, "p01": p01,
        "steady_state_detection": _div(p01, a),
        "timestep_ratio": a,
        "d_star": _div(p01, a),
        "miss_half_life": miss_half_life,
        "correlation_half_life": corr_half_life,
    }


def likelihood_ratio_test(counts: NDArray) -> dict[str, float]:
    """One-sided LR test of the Markov chain (p11 > p01) against i.i.d. misses (module docstring)."""
    c = np.asarray(counts, np.float64)
    n11, n10, n01, n00 = (c[_C[k]] for k in ("n11", "n10", "n01", "n00"))
    p11, p01 = n11 / max(n11 + n10, 1), n01 / max(n01 + n00, 1)
    p = (n11 + n01) / max(n11 + n10 + n01 + n00, 1)
    markov = xlogy(n11, p11) + xlogy(n10, 1 - p11) + xlogy(n01, p01) + xlogy(n00, 1 - p01)
    iid = xlogy(n11 + n01, p) + xlogy(n10 + n00, 1 - p)
    lr = max(2.0 * (markov - iid), 0.0)
    z = float(np.sign(p11 - p01) * np.sqrt(lr))
    return {"statistic": lr, "signed_root": z, "p_value": float(norm.sf(z))}


def permutation_test(segments: Segments, n_permutations: int, rng: np.random.Generator,
                     chunk: int = 100) -> dict[str, float]:
    """One-sided within-segment permutation test on the number of miss→miss pairs (module docstring).

    A within-segment shuffle is ``argsort(segment + U[0, 1))``: segments are contiguous and sorted,
    so adding uniform noise to the integer segment index shuffles inside each segment only, for
    ``chunk`` permutations in one vectorised argsort.
    """
    v, seg = segments.detected, segments.segment.astype(np.float64)
    same = segments.same_segment
    observed = int(np.sum(~v[:-1] & ~v[1:] & same)) if len(v) > 1 else 0
    null = []
    for done in range(0, n_permutations, chunk):
        size = min(chunk, n_permutations - done)
        order = np.argsort(seg[None, :] + rng.random((size, len(v))), axis=1)
        shuffled = v[order]
        null.append(np.sum(~shuffled[:, :-1] & ~shuffled[:, 1:] & same[None, :], axis=1))
    null_counts = np.concatenate(null) if null else np.zeros(0)
    return {
        "statistic": "miss->miss pairs within segments (runs test), each segment's miss count kept",
        "observed": float(observed),
        "null_mean": float(null_counts.mean()) if len(null_counts) else float("nan"),
        "null_std": float(null_counts.std()) if len(null_counts) else float("nan"),
        "n_permutations": int(n_permutations),
        "p_value": float((1 + np.sum(null_counts >= observed)) / (1 + len(null_counts))),
    }


def streak_histogram(lengths: NDArray, miss_rate: float, max_length: int | None = None) -> dict[str, list]:
    """Observed miss-streak length frequencies against the geometric law of independent misses.

    Under independent misses at rate q, a streak has length k with probability (1 − q)·q^(k−1)
    (ignoring truncation by segment ends, which shortens streaks and so favours independence).
    """
    lengths = np.asarray(lengths, np.int64)
    top = int(max_length or (lengths.max() if len(lengths) else 1))
    k = np.arange(1, top + 1)
    counts = np.bincount(np.minimum(lengths, top), minlength=top + 1)[1:]
    total = max(len(lengths), 1)
    return {"length": k.tolist(), "count": counts.tolist(), "fraction": (counts / total).tolist(),
            "geometric": ((1 - miss_rate) * miss_rate ** (k - 1)).tolist()}


_INTEGER_STATS = ("n_obs", "n_miss", "n_pairs", "n_streaks")


def _summary(values: dict[str, NDArray]) -> dict[str, float | int]:
    return {k: int(v) if k in _INTEGER_STATS else float(v) for k, v in values.items()}


def bootstrap_ci(boot: dict[str, NDArray], level: float = 0.95) -> dict[str, list[float]]:
    """Percentile intervals of every bootstrap statistic (NaN resamples, e.g. no streaks, dropped)."""
    lo, hi = 50 * (1 - level), 50 * (1 + level)
    out = {}
    for key, values in boot.items():
        finite = values[np.isfinite(values)]
        out[key] = [float(np.percentile(finite, lo)), float(np.percentile(finite, hi))] if len(finite) else [
            float("nan"), float("nan")]
    return out


def analyse_misses(segments: Segments, n_bootstrap: int, rng: np.random.Generator, n_permutations: int = 1000,
                   permutation_rng: np.random.Generator | None = None) -> tuple[dict, NDArray[np.int64]]:
    """All miss statistics, both tests and bootstrap CIs over objects; also returns the streak lengths.

    ``permutation_rng`` (default ``rng``) lets the permutation test draw from its own stream, so
    changing ``n_bootstrap`` does not change the test's p-value.
    """
    counts = object_counts(segments)
    point = _summary(miss_statistics(counts.sum(axis=0)))
    r = runs(segments)
    streaks = r.length[~r.value]
    weights = rng.multinomial(segments.n_objects, np.full(segments.n_objects, 1 / max(segments.n_objects, 1)),
                              size=n_bootstrap) if segments.n_objects else np.zeros((n_bootstrap, 0))
    boot = miss_statistics(weights @ counts)  # no objects: all-NaN resamples, so every CI key exists
    stats = {
        **point,
        "n_objects": segments.n_objects,
        "n_segments": segments.n_segments,
        "transition_matrix": {"from_hit": [point["p11"], 1 - point["p11"]],
                              "from_miss": [point["p01"], 1 - point["p01"]],
                              "columns": ["to_hit", "to_miss"]},
        "ci95": bootstrap_ci(boot),
        "n_bootstrap": int(n_bootstrap),
        "bootstrap_unit": "scored GT track (scene, track id), resampled with replacement",
        "permutation_test": permutation_test(segments, n_permutations, permutation_rng or rng),
        "likelihood_ratio_test": likelihood_ratio_test(counts.sum(axis=0)),
        "streak_histogram": streak_histogram(streaks, point["miss_rate"]),
    }
    return stats, streaks
