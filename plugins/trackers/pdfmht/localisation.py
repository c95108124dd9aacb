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
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

#: Midpoint nodes over half a period of cos s (the integrand is even in s).
NODES = 48
_COS = np.cos((np.arange(NODES) + 0.5) * np.pi / NODES)


def disc_probability(cov: NDArray) -> NDArray:
    """``(n,)`` probability that a zero-mean 2-D Gaussian of covariance ``cov (n, 2, 2)`` falls in the unit disc."""
    cov = np.asarray(cov, np.float64)
    a, b, c = cov[:, 0, 0], 0.5 * (cov[:, 0, 1] + cov[:, 1, 0]), cov[:, 1, 1]
    mu = 0.5 * (a + c)
    delta = np.sqrt(0.25 * np.square(a - c) + np.square(b))
    m = np.maximum(mu[:, None] + delta[:, None] * _COS[None, :], 0.0)  # λ₂ ≥ 0 up to rounding
    with np.errstate(divide="ignore"):
        inside = -np.expm1(-0.5 / m)  # m = 0 (no uncertainty along that direction): 1
    return np.clip(inside.mean(axis=1), 0.0, 1.0)


def match_probability(heading: NDArray, cov_xy: NDArray, along: float, across: float) -> NDArray:
    """``(n,)`` probability that the true centre lies in the ellipse of semi-axes ``along`` × ``across``
    (metres, along and across ``heading (n,)``) around the estimate, given its x-y covariance ``cov_xy (n, 2, 2)``.
    """
    heading = np.asarray(heading, np.float64)
    cov_xy = np.asarray(cov_xy, np.float64)
    cos, sin = np.cos(heading), np.sin(heading)
    sxx, sxy, syy = cov_xy[:, 0, 0], 0.5 * (cov_xy[:, 0, 1] + cov_xy[:, 1, 0]), cov_xy[:, 1, 1]
    # Rᵀ Σ R with R = [[cos, −sin], [sin, cos]]: the covariance along (0) and across (1) the heading
    s_aa = cos * cos * sxx + 2 * cos * sin * sxy + sin * sin * syy
    s_cc = sin * sin * sxx - 2 * cos * sin * sxy + cos * cos * syy
    s_ac = -cos * sin * sxx + (cos * cos - sin * sin) * sxy + cos * sin * syy
    scaled = np.empty((len(heading), 2, 2))
    scaled[:, 0, 0] = s_aa / (along * along)
    scaled[:, 1, 1] = s_cc / (across * across)
    scaled[:, 0, 1] = scaled[:, 1, 0] = s_ac / (along * across)
    return disc_probability(scaled)
