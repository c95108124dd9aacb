"""The report's boxes predicted ahead (SPEC §1.8 prediction mode), computing only what the boxes depend on.

Why: predicting every reported object ten frames ahead was the largest single computation of a frame
(issue 17), and its covariance work is mostly wasted: only the boxes are reported. In one step of
:func:`.motion.predict` then :func:`.motion.reorient`, the mean reads the covariance only at P[2, 2],
P[2, 5], P[5, 5] and column 6 (the turn-rate damping gain), and those entries, with the block of rows
and columns 2–6, are computed from that block and from P[0, 6], P[1, 6] alone: the rest of rows and
columns 0 and 1 (the position) never flows back into them. So this predictor runs the same
operations, in the same order, on the block 2–6 and on P[0, 6], P[1, 6] only, and its means, hence
its boxes, are bit for bit those of the full prediction (``motion.predict_rows_ahead``, which
``tests/trackers/test_pdfmht_fused.py`` compares it with); the other covariance entries are left stale.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from plugins.trackers.pdfmht.motion import TWO_PI, wrap_angle


@njit(cache=True)
def _predict_one(m: NDArray, p: NDArray, col: NDArray, dt: float, q2dt: NDArray, damping_variance: float) -> None:
    """:func:`.motion.predict` of one object, restricted to the entries its means need (module docstring)."""
    th, v, om = m[2], m[5], m[6]
    c, s = math.cos(th), math.sin(th)
    paa, pav = p[2, 2], p[2, 5]
    m[0] += c * v * dt * (1.0 - paa / 2.0) - s * dt * pav
    m[1] += s * v * dt * (1.0 - paa / 2.0) + c * dt * pav
    m[2] = th + om * dt
    f02, f05, f12, f15 = -s * dt * v, c * dt, c * dt * v, s * dt
    for j in range(2, 7):  # F P: rows 0 and 1 only at column 6; row 2 after them
        if j == 6:
            p[0, 6] += f02 * p[2, 6] + f05 * p[5, 6]
            p[1, 6] += f12 * p[2, 6] + f15 * p[5, 6]
        p[2, j] += dt * p[6, j]
    for i in range(2, 7):  # (F P) Fᵀ: column 2 of the block (columns 0 and 1 are not needed)
        p[i, 2] += dt * p[i, 6]
    for i in range(2, 7):  # the second-order term only touches the position block
        p[i, i] += q2dt[i]
    if m[5] < -2.0 - 2.0 * math.sqrt(max(p[5, 5], 0.0)):  # driving backwards: flip the heading
        m[5] = -m[5]
        for i in range(2, 7):
            if i != 5:
                p[i, 5] = -p[i, 5]
                p[5, i] = -p[5, i]
        m[2] = (m[2] % TWO_PI) - math.pi
    gain_den = p[6, 6] + damping_variance
    innovation = -m[6]
    for i in range(7):
        col[i] = p[i, 6]
    for i in range(7):
        m[i] += col[i] / gain_den * innovation
    for i in range(2, 7):
        for j in range(i, 7):
            t = col[i] * col[j] / gain_den
            p[i, j] -= t
            if j != i:
                p[j, i] -= t
    p[0, 6] -= col[0] * col[6] / gain_den
    p[1, 6] -= col[1] * col[6] / gain_den
    m[2] = wrap_angle(m[2])


@njit(cache=True)
def boxes_ahead(mean: NDArray, cov: NDArray, rows: NDArray, future_ego: NDArray, heading_scale: float, dt: float,
                q2dt: NDArray, damping_variance: float, out: NDArray) -> None:
    """``out (n, 5)`` ← ``motion.predict_rows_ahead(mean, cov, rows, future_ego, …)`` (the state is not touched)."""
    yaw = np.empty(future_ego.shape[0])
    for h in range(future_ego.shape[0]):
        yaw[h] = math.atan2(future_ego[h, 1, 0], future_ego[h, 0, 0])
    m = np.empty(7)
    p = np.empty((7, 7))
    col = np.empty(7)
    for a in range(rows.shape[0]):
        k = rows[a]
        for i in range(7):
            m[i] = mean[k, i]
            for j in range(7):
                p[i, j] = cov[k, i, j]
        for j in range(7):
            p[2, j] *= heading_scale
        for i in range(7):
            p[i, 2] *= heading_scale
        for h in range(future_ego.shape[0]):
            _predict_one(m, p, col, dt, q2dt, damping_variance)
            e = future_ego[h]  # motion.reorient: the means, and rows 0, 1 at column 6
            r00, r01, r10, r11 = e[0, 0], e[0, 1], e[1, 0], e[1, 1]
            x, y = m[0], m[1]
            m[0] = r00 * x + r01 * y + e[0, 3]
            m[1] = r10 * x + r11 * y + e[1, 3]
            m[2] = wrap_angle(m[2] + yaw[h])
            u, w = p[0, 6], p[1, 6]
            p[0, 6] = r00 * u + r01 * w
            p[1, 6] = r10 * u + r11 * w
        for j in range(5):
            out[a, j] = abs(m[j]) if j >= 3 else m[j]
