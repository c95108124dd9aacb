"""numba kernels of tracker ``ab3dmot``: the element-wise parts of one frame, over the ``(K, 10)`` states.

Why they exist: the filter handles a few tracks per frame, so the NumPy version spent almost all its
time in the overhead of many tiny array operations, not in arithmetic. These kernels do the same
arithmetic in one call each, in the same floating-point order, so every result is bit-identical:

* the prediction ``x F^T`` and ``F P F^T + Q`` only ever add two numbers (F is the identity plus ones
  at (i, i + 7)), so BLAS's sum with exact zero and unit products equals the single addition here;
* the box columns, the measurement rows and the orientation correction are element-wise.

The gain matrix and the covariance update (general 7×7 solves and 10×10 products) stay in NumPy
(:mod:`.ab3dmot`): a hand-written loop could sum in a different order than LAPACK/BLAS.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numpy.typing import NDArray

_PI = np.pi
_TWO_PI = 2 * np.pi


@nb.njit(cache=True, inline="always")
def _wrap(angle: float) -> float:
    """:func:`framework.types.wrap_angle` of one angle (numba's float ``%`` is NumPy's/Python's)."""
    return (angle + _PI) % _TWO_PI - _PI


@nb.njit(cache=True, inline="always")
def _non_negative(value: float) -> float:
    """``np.maximum(value, 0.0)`` of one number (a tie keeps ``value``, as NumPy does)."""
    return value if value >= 0.0 else 0.0


@nb.njit(cache=True)
def predict(x: NDArray, P: NDArray, Q: NDArray, hit_streak: NDArray, since_update: NDArray) -> None:
    """In place: ``x ← x F^T`` (θ wrapped), ``P ← F P F^T + Q``, hit streak reset after a miss, age + 1."""
    for k in range(x.shape[0]):
        for i in range(3):
            x[k, i] = x[k, i] + x[k, i + 7]
        x[k, 3] = _wrap(x[k, 3])
        p = P[k]
        for i in range(3):          # F P: row i gains row i + 7
            for j in range(10):
                p[i, j] = p[i, j] + p[i + 7, j]
        for i in range(10):         # (F P) F^T: column j gains column j + 7
            for j in range(3):
                p[i, j] = p[i, j] + p[i, j + 7]
        for i in range(10):
            for j in range(10):
                p[i, j] = p[i, j] + Q[i, j]
        if since_update[k] > 0:
            hit_streak[k] = 0
        since_update[k] += 1


@nb.njit(cache=True)
def box_columns(rows: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """``(bev, z_centre, half_height)`` of rows ``[x, y, z_bottom, θ, l, w, h, ...]`` (sizes clipped at 0)."""
    n = rows.shape[0]
    bev = np.empty((n, 5))
    z = np.empty(n)
    hh = np.empty(n)
    for k in range(n):
        bev[k, 0] = rows[k, 0]
        bev[k, 1] = rows[k, 1]
        bev[k, 2] = _wrap(rows[k, 3])
        bev[k, 3] = _non_negative(rows[k, 4]) / 2
        bev[k, 4] = _non_negative(rows[k, 5]) / 2
        h = _non_negative(rows[k, 6])
        z[k] = rows[k, 2] + h / 2
        hh[k] = h / 2
    return bev, z, hh


@nb.njit(cache=True)
def measurement_rows(bev: NDArray, z: NDArray, half_height: NDArray) -> NDArray:
    """``(N, 7)`` rows ``[x, y, z_bottom, θ, l, w, h]`` (full sizes, θ wrapped) of 3-D boxes."""
    n = bev.shape[0]
    out = np.empty((n, 7))
    for k in range(n):
        out[k, 0] = bev[k, 0]
        out[k, 1] = bev[k, 1]
        out[k, 2] = z[k] - half_height[k]
        out[k, 3] = _wrap(bev[k, 2])
        out[k, 4] = 2 * bev[k, 3]
        out[k, 5] = 2 * bev[k, 4]
        out[k, 6] = 2 * half_height[k]
    return out


@nb.njit(cache=True)
def orientation_correction(track_theta: NDArray, det_theta: NDArray) -> NDArray:
    """:func:`.ab3dmot.orientation_correction`, one pair at a time (same operations, same order)."""
    out = np.empty(track_theta.shape[0])
    for k in range(track_theta.shape[0]):
        trk = _wrap(track_theta[k])
        det = _wrap(det_theta[k])
        diff = math.fabs(det - trk)
        if diff > _PI / 2 and diff < 1.5 * _PI:
            trk = _wrap(trk + _PI)
        if math.fabs(det - trk) >= 1.5 * _PI:
            trk = trk + (_TWO_PI if det > trk else -_TWO_PI)
        out[k] = trk
    return out
