"""How likely an estimate is close enough to its object to be matched (issue 15, ``tracker.report_score``).

PDFMHT's reported score, existence × genuity, says whether an object is there; it says nothing
about whether the estimate is *where* the object is. The evaluation matches an estimate to the
ground truth only when their BEV IoU exceeds 0.3, so a real car tracked meters off in range is a
false positive (and a miss) whatever its existence. ``tracker.report_score=localised`` multiplies
the score by the probability that the true centre lies in the *match region* around the
estimate, given the estimate's x-y covariance.

Match region. For two equal boxes of length L and width W with the same heading, offset by
(a, c) along and across it, IoU = o / (2LW − o) with o = (L − |a|)(W − |c|), so IoU > t ⇔
(1 − |a|/L)(1 − |c|/W) > 2t / (1 + t). For t = 0.3 and a 4.5 × 1.8 m car the offset may reach
2.42 m along and 0.97 m across (one axis at a time). The region is bounded by hyperbolas; we use
the largest ellipse with the same aspect ratio inside it (0.842 × those semi-axes: 2.04 m along
the estimate's heading, 0.82 m across), because the estimate's own size and heading errors only
shrink the region. The semi-axes are ``tracker.report_match_along`` / ``report_match_across``.

Probability. With the offset e ~ N(0, Σ) expressed in the ellipse's frame and scaled by its
semi-axes (so the region is the unit disc), S = D⁻¹ Rᵀ Σ R D⁻¹ has eigenvalues λ₁, λ₂ and, with
e = √λ₁ r cos t · u₁ + √λ₂ r sin t · u₂ for standard-normal (r, t),

    P(|e| < 1) = 1/(2π) ∫₀^{2π} 1 − exp(−1 / (2 m(t))) dt,   m(t) = λ₁ cos²t + λ₂ sin²t
               = 1/π ∫₀^π 1 − exp(−1 / (2 (μ + δ cos s))) ds,  μ = tr S / 2, δ = √((S₀₀ − S₁₁)²/4 + S₀₁²),

exact; the integrand is smooth and periodic, so the midpoint rule on :data:`NODES` points converges
geometrically (error < 1e-4 against 200 000 nodes for std ratios up to 1000 and variances from 1e-4
to 100 semi-axes², < 1e-6 for std ratios up to 10). No eigendecomposition, no per-object Python
loop: one ``(n, NODES)`` array.

Speed (issue 17): the arithmetic runs in two numba kernels around one numpy ``expm1`` on that array. The
exponential stays numpy's because numpy's vectorised ``expm1`` and the C library's (what numba calls) differ
in the last bit for some arguments, and the reported scores must not change; the node mean repeats numpy's
pairwise summation (:func:`_numpy_mean`) for the same reason.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

#: Midpoint nodes over half a period of cos s (the integrand is even in s); at most 128 (:func:`_numpy_mean`).
NODES = 48
COS = np.cos((np.arange(NODES) + 0.5) * np.pi / NODES)


@njit(cache=True, error_model="numpy")
def _exponents(a: float, b: float, c: float, nodes: NDArray, out: NDArray) -> None:
    """``out[j] = −1 / (2 m(s_j))`` for the disc integral of covariance [[a, b], [b, c]] (module docstring).

    m is clipped at 0 the way ``np.maximum(m, 0.0)`` does (NaN kept, −0 → +0), so m = 0 gives −inf.
    """
    mu = 0.5 * (a + c)
    delta = math.sqrt(0.25 * ((a - c) * (a - c)) + b * b)
    for j in range(nodes.shape[0]):
        m = mu + delta * nodes[j]
        if not (m > 0.0 or m != m):
            m = 0.0
        out[j] = -0.5 / m


@njit(cache=True)
def _numpy_mean(row: NDArray) -> float:
    """Mean of ``−row`` summed exactly as numpy's ``mean(axis=1)`` sums a row of at most 128 (pairwise, 8 lanes)."""
    n = row.shape[0]
    if n < 8:
        res = 0.0
        for t in range(n):
            res += -row[t]
        return (0.0 + res) / n
    r0, r1, r2, r3 = -row[0], -row[1], -row[2], -row[3]
    r4, r5, r6, r7 = -row[4], -row[5], -row[6], -row[7]
    end = n - n % 8
    for t in range(8, end, 8):
        r0 += -row[t]
        r1 += -row[t + 1]
        r2 += -row[t + 2]
        r3 += -row[t + 3]
        r4 += -row[t + 4]
        r5 += -row[t + 5]
        r6 += -row[t + 6]
        r7 += -row[t + 7]
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    for t in range(end, n):
        res += -row[t]
    return (0.0 + res) / n


@njit(cache=True)
def disc_from_expm1(e: NDArray, out: NDArray) -> None:
    """``out[i] = clip(mean_j(−e[i, j]), 0, 1)``: P(inside) from ``e = expm1(exponents)`` (np.clip's NaN rule)."""
    for i in range(e.shape[0]):
        x = _numpy_mean(e[i])
        out[i] = 0.0 if x < 0.0 else 1.0 if x > 1.0 else x


@njit(cache=True, error_model="numpy")
def _disc_exponents(cov: NDArray, nodes: NDArray, out: NDArray) -> None:
    """:func:`_exponents` of every ``cov[i] (2, 2)`` (off-diagonal averaged)."""
    for i in range(cov.shape[0]):
        _exponents(cov[i, 0, 0], 0.5 * (cov[i, 0, 1] + cov[i, 1, 0]), cov[i, 1, 1], nodes, out[i])


@njit(cache=True, error_model="numpy")
def match_exponents(heading: NDArray, cov: NDArray, rows: NDArray, along: float, across: float, nodes: NDArray,
                     out: NDArray) -> None:
    """:func:`_exponents` of the match ellipse of ``rows`` of ``heading (K,)``/``cov (K, ≥2, ≥2)``: the x-y
    covariance turned into the heading's frame and scaled by the semi-axes (:func:`match_probability`)."""
    for i in range(rows.shape[0]):
        k = rows[i]
        cos, sin = math.cos(heading[k]), math.sin(heading[k])
        sxx, sxy, syy = cov[k, 0, 0], 0.5 * (cov[k, 0, 1] + cov[k, 1, 0]), cov[k, 1, 1]
        s_aa = cos * cos * sxx + 2 * cos * sin * sxy + sin * sin * syy
        s_cc = sin * sin * sxx - 2 * cos * sin * sxy + cos * cos * syy
        s_ac = -cos * sin * sxx + (cos * cos - sin * sin) * sxy + cos * sin * syy
        off = s_ac / (along * across)
        _exponents(s_aa / (along * along), 0.5 * (off + off), s_cc / (across * across), nodes, out[i])


def _from_exponents(exponents: NDArray) -> NDArray:
    out = np.empty(len(exponents))
    if len(exponents):
        disc_from_expm1(np.expm1(exponents), out)
    return out


def disc_probability(cov: NDArray) -> NDArray:
    """``(n,)`` probability that a zero-mean 2-D Gaussian of covariance ``cov (n, 2, 2)`` falls in the unit disc."""
    cov = np.ascontiguousarray(cov, np.float64)
    exponents = np.empty((len(cov), NODES))
    _disc_exponents(cov, COS, exponents)
    return _from_exponents(exponents)


def match_probability(heading: NDArray, cov_xy: NDArray, along: float, across: float) -> NDArray:
    """``(n,)`` probability that the true centre lies in the ellipse of semi-axes ``along`` × ``across``
    (metres, along and across ``heading (n,)``) around the estimate, given its x-y covariance ``cov_xy (n, 2, 2)``.
    """
    heading = np.ascontiguousarray(heading, np.float64)
    return slot_match_probability(heading, np.ascontiguousarray(cov_xy, np.float64), np.arange(len(heading)),
                                  along, across)


def slot_match_probability(heading: NDArray, cov: NDArray, rows: NDArray, along: float, across: float) -> NDArray:
    """:func:`match_probability` of objects ``rows`` read in place: ``heading (K,)``, covariance ``cov (K, n, n)``
    whose top-left 2 × 2 is the x-y block (the tracker's state arrays, no copies)."""
    exponents = np.empty((len(rows), NODES))
    match_exponents(heading, cov, rows, float(along), float(across), COS, exponents)
    return _from_exponents(exponents)
