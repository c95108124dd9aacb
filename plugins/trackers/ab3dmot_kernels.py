"""numba kernels of tracker ``ab3dmot``: the steps of one frame, over the ``(K, 10)`` states.

Why they exist: the filter handles a few tracks per frame, so the NumPy version spent almost all its
time in the overhead of many tiny array operations, not in arithmetic. These kernels do the same
arithmetic in one call each, in the same floating-point order, so every result is bit-identical:

* the prediction ``x F^T`` and ``F P F^T + Q`` only ever add two numbers (F is the identity plus ones
  at (i, i + 7)), so BLAS's sum with exact zero and unit products equals the single addition here;
* the box columns, the measurement rows and the orientation correction are element-wise;
* the update's ``K (z - Hx)`` is summed in the order NumPy's ``einsum`` sums, and its 10×10 products
  are numba's ``@``, which calls the same BLAS ``gemm`` as NumPy's ``matmul``;
* the gain's 7×7 solve is NumPy's own LAPACK ``dgesv`` (:mod:`.numpy_gesv`): numba's
  ``np.linalg.solve`` calls SciPy's LAPACK, which rounds differently from NumPy's.

:mod:`.ab3dmot_frame` runs them in two calls per frame. tests/trackers/test_ab3dmot_kernels.py pins
every kernel against the NumPy formulas, bit for bit, so a BLAS that sums differently is caught.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numpy.typing import NDArray

from plugins.trackers.ego_boxes import move_columns, times_transpose
from plugins.trackers.numpy_gesv import solve_fortran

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


@nb.njit(cache=True, inline="always")
def _corrected_heading(track_theta: float, det_theta: float) -> float:
    """:func:`.ab3dmot.orientation_correction` of one pair (same operations, same order)."""
    trk = _wrap(track_theta)
    det = _wrap(det_theta)
    diff = math.fabs(det - trk)
    if diff > _PI / 2 and diff < 1.5 * _PI:
        trk = _wrap(trk + _PI)
    if math.fabs(det - trk) >= 1.5 * _PI:
        trk = trk + (_TWO_PI if det > trk else -_TWO_PI)
    return trk


@nb.njit(cache=True)
def orientation_correction(track_theta: NDArray, det_theta: NDArray) -> NDArray:
    """:func:`.ab3dmot.orientation_correction`, one pair at a time."""
    out = np.empty(track_theta.shape[0])
    for k in range(track_theta.shape[0]):
        out[k] = _corrected_heading(track_theta[k], det_theta[k])
    return out


@nb.njit(cache=True)
def update(x: NDArray, P: NDArray, tracks: NDArray, z: NDArray, detections: NDArray) -> None:
    """In place: the Kalman update of tracks ``tracks[m]`` with measurements ``z[detections[m]]``.

    Same operations in the same order as the batched NumPy version (filterpy's Joseph form): the
    heading corrected (:func:`.ab3dmot.orientation_correction`), ``S = H P Hᵀ + R``, the gain ``K = P Hᵀ S⁻¹``
    by NumPy's LAPACK ``dgesv`` (:mod:`.numpy_gesv`, the call ``np.linalg.solve`` makes),
    ``x + Σ_j K_ij (z - Hx)_j`` summed in j order, θ wrapped, then ``(I - KH) P (I - KH)ᵀ + K Kᵀ``
    with the products by BLAS (numba's ``@``, the same kernels as NumPy's ``matmul``).
    """
    s_t = np.empty((7, 7))          # Sᵀ, i.e. S in the Fortran order dgesv reads
    gain = np.empty((10, 7))        # (H P)ᵀ in, Kᵀᵀ = K out: dgesv's Fortran-order X = S⁻¹ H P
    work, pivots = np.empty(5, np.int64), np.empty(7, np.int64)
    xs = np.empty(10)
    residual = np.empty(7)
    for m in range(tracks.shape[0]):
        k, d = tracks[m], detections[m]
        for i in range(10):
            xs[i] = x[k, i]
        xs[3] = _corrected_heading(xs[3], z[d, 3])
        for i in range(7):
            for j in range(7):
                s_t[j, i] = P[k, i, j] + (1.0 if i == j else 0.0)
            for j in range(10):
                gain[j, i] = P[k, i, j]
        solve_fortran(s_t, gain, work, pivots)
        for j in range(7):
            residual[j] = z[d, j] - xs[j]
        for i in range(10):
            acc = 0.0
            for j in range(7):
                acc += gain[i, j] * residual[j]
            x[k, i] = xs[i] + acc
        x[k, 3] = _wrap(x[k, 3])
        i_kh = np.eye(10)
        for i in range(10):
            for j in range(7):
                i_kh[i, j] = i_kh[i, j] - gain[i, j]
        P[k] = (i_kh @ np.ascontiguousarray(P[k])) @ np.ascontiguousarray(i_kh.T) + gain @ np.ascontiguousarray(gain.T)


@nb.njit(cache=True)
def compensate_ego(x: NDArray, ego_from_previous: NDArray) -> None:
    """In place: positions ``x[:, 0:3] @ Rᵀ + t`` of the ego step ``[R t]`` (2022); heading, velocity kept."""
    if x.shape[0] == 0:
        return
    moved = times_transpose(x[:, 0:3], ego_from_previous[:3, :3])
    for k in range(x.shape[0]):
        for i in range(3):
            x[k, i] = moved[k, i] + ego_from_previous[i, 3]


@nb.njit(cache=True)
def ahead_boxes(x: NDArray, horizon: int, back: NDArray, ego_relative: bool, motion: NDArray,
                yaw: float) -> tuple[NDArray, NDArray, NDArray]:
    """``(bev, z, half_height)`` of the states ``x`` extrapolated ``horizon`` frames, in the future frame.

    The operations of the NumPy prediction (module notes of :mod:`.ab3dmot`) then ``move_boxes``, in
    order: for an ego-relative velocity (no ego compensation) ``v - (p - (p backᵀ[:3, :3] + back[:3, 3]))``
    with ``back`` the inverse of the last ego step; ``p + h·v``; the box columns; the centres times ``motionᵀ`` and the
    headings turned by ``yaw`` (the products by BLAS, as NumPy's).
    """
    n = x.shape[0]
    position = np.ascontiguousarray(x[:, 0:3])
    velocity = np.ascontiguousarray(x[:, 7:10])
    if ego_relative:
        static = times_transpose(position, back[:3, :3])
        for k in range(n):
            for i in range(3):
                velocity[k, i] = velocity[k, i] - (position[k, i] - (static[k, i] + back[i, 3]))
    ahead = np.empty((n, 7))
    for k in range(n):
        for i in range(7):
            ahead[k, i] = x[k, i]
        for i in range(3):
            ahead[k, i] += horizon * velocity[k, i]
    bev, z, hh = box_columns(ahead)
    return bev, move_columns(bev, z, motion, yaw), hh


@nb.njit(cache=True)
def birth_report_delete(x: NDArray, P: NDArray, counts: NDArray, raw: NDArray, n_old: int, z: NDArray,
                        z_raw: NDArray, matched: NDArray, next_id: int, P0: NDArray, report_all: bool, min_hits: int,
                        max_age: int) -> tuple[int, NDArray]:
    """In place, steps 5-7 of a frame: the tracks deleted, a track born at every unmatched detection.

    ``x, P, counts, raw`` are buffers whose first ``n_old`` rows are the tracks, with room for
    ``n_old + len(z)``. A track is kept while ``time_since_update < max_age`` (``max_age >= 1``, so a
    new track always is) and reported while kept and (``hits >= min_hits`` or ``report_all``). The
    kept tracks move up in order, the new ones follow (ids from ``next_id``; zero velocity, ``P0``,
    one hit; counts columns: id, hits, streak, time since update). Returns the number of tracks now
    and the rows of the reported ones, in order (a reported track is always kept).
    """
    n_det = z.shape[0]
    born = np.ones(n_det, np.bool_)
    for d in matched:
        born[d] = False
    reported = np.empty(n_old + n_det, np.int64)
    n_rep = i = 0
    for k in range(n_old):
        if counts[k, 3] >= max_age:
            continue
        if counts[k, 1] >= min_hits or report_all:
            reported[n_rep] = i
            n_rep += 1
        if i != k:
            x[i], P[i], counts[i], raw[i] = x[k], P[k], counts[k], raw[k]
        i += 1
    for d in range(n_det):
        if not born[d]:
            continue
        x[i, :7] = z[d]
        x[i, 7:] = 0.0
        P[i] = P0
        counts[i, 0], counts[i, 1], counts[i, 2], counts[i, 3] = next_id, 1, 1, 0
        raw[i] = z_raw[d]
        next_id += 1
        if min_hits <= 1 or report_all:
            reported[n_rep] = i
            n_rep += 1
        i += 1
    return i, reported[:n_rep]
