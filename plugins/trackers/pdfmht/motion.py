"""PDFMHT's object state: the 7-state BEV motion model and the box measurement model (SPEC §1.2–1.3).

State (per object slot): x, y [m], θ [rad, wrapped to [-π, π)], l, w (**half** length and width
[m]), v (speed along the heading [m/s]) and ω (turn rate [rad/s]); covariance 7×7. All kernels
are numba loops over object slots, so no per-object Python code runs in the per-frame path.

Differences from the authors' code (SPEC §7.10), decided deliberately:

* **Ego motion rotates the covariance.** v2 rotates the x-y covariance block on a copy that is
  never written back, so uncertainty stays aligned with the old ego heading after a turn; we
  apply P ← J P Jᵀ (as the authors' v1 and fusion code do).
* **The ego transform is the calibrated one** (:meth:`framework.types.SequenceInfo.bev_motion`):
  IMU motion conjugated into the camera/BEV frame, where v2 applied the IMU-frame transform to
  camera-frame states directly (a lever-arm error of ~1 m between IMU and camera).
* **Invalid states are dropped, not asserted.** v2 asserts on out-of-range means and covariances;
  we delete such an object (existence 0) so a long run cannot crash on one bad update.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from framework.api import FloatArray
from plugins.trackers.pdfmht import lapack

TWO_PI = 2.0 * math.pi
LOG_2PI = math.log(2.0 * math.pi)
#: Cost of a gated (impossible) pair in the association matrix (the authors' value).
GATED = 100.0


@njit(cache=True)
def wrap_angle(angle: float) -> float:
    """``angle`` wrapped to [-π, π) (every kernel of the state wraps the heading the same way)."""
    return (angle + math.pi) % TWO_PI - math.pi


@njit(cache=True)
def reorient(mean: FloatArray, cov: FloatArray, alive: np.ndarray, motion: FloatArray) -> None:
    """Move every live object into the current ego frame: p ← R p + t, θ += yaw, P ← J P Jᵀ."""
    r00, r01, r10, r11 = motion[0, 0], motion[0, 1], motion[1, 0], motion[1, 1]
    tx, ty = motion[0, 3], motion[1, 3]
    yaw = math.atan2(r10, r00)
    for k in range(mean.shape[0]):
        if not alive[k]:
            continue
        x, y = mean[k, 0], mean[k, 1]
        mean[k, 0] = r00 * x + r01 * y + tx
        mean[k, 1] = r10 * x + r11 * y + ty
        mean[k, 2] = wrap_angle(mean[k, 2] + yaw)
        p = cov[k]
        for j in range(7):  # rows 0, 1 ← R · rows 0, 1
            a, b = p[0, j], p[1, j]
            p[0, j] = r00 * a + r01 * b
            p[1, j] = r10 * a + r11 * b
        for i in range(7):  # columns 0, 1 ← columns 0, 1 · Rᵀ
            a, b = p[i, 0], p[i, 1]
            p[i, 0] = r00 * a + r01 * b
            p[i, 1] = r10 * a + r11 * b


@njit(cache=True)
def predict(mean: FloatArray, cov: FloatArray, alive: np.ndarray, dt: float, q2dt: FloatArray,
            damping_variance: float) -> None:
    """One motion step of every live object (SPEC §1.2 steps 1–6), in place.

    Second-order mean correction for the heading uncertainty, linearised covariance propagation
    plus the second-order term, process noise, the backward-motion flip, then the turn-rate
    damping pseudo-measurement ω = 0 applied as a full Kalman update.
    """
    col = np.empty(7)  # scratch: column 6 of the covariance before the damping update
    for k in range(mean.shape[0]):
        if not alive[k]:
            continue
        p = cov[k]
        th, v, om = mean[k, 2], mean[k, 5], mean[k, 6]
        c, s = math.cos(th), math.sin(th)
        paa, pav, pvv = p[2, 2], p[2, 5], p[5, 5]
        mean[k, 0] += c * v * dt * (1.0 - paa / 2.0) - s * dt * pav
        mean[k, 1] += s * v * dt * (1.0 - paa / 2.0) + c * dt * pav
        mean[k, 2] = th + om * dt
        f02, f05, f12, f15 = -s * dt * v, c * dt, c * dt * v, s * dt
        for j in range(7):  # F P: rows 0 and 1 use the old row 2, so update row 2 last
            p[0, j] += f02 * p[2, j] + f05 * p[5, j]
            p[1, j] += f12 * p[2, j] + f15 * p[5, j]
            p[2, j] += dt * p[6, j]
        for i in range(7):  # (F P) Fᵀ
            p[i, 0] += f02 * p[i, 2] + f05 * p[i, 5]
            p[i, 1] += f12 * p[i, 2] + f15 * p[i, 5]
            p[i, 2] += dt * p[i, 6]
        m2 = (pav * pav + paa * pvv) * dt * dt
        p[0, 0] += s * s * m2
        p[1, 1] += c * c * m2
        p[0, 1] -= c * s * m2
        p[1, 0] -= c * s * m2
        for i in range(7):
            p[i, i] += q2dt[i]
        if mean[k, 5] < -2.0 - 2.0 * math.sqrt(max(p[5, 5], 0.0)):  # driving backwards: flip the heading
            mean[k, 5] = -mean[k, 5]
            for i in range(7):
                if i != 5:
                    p[i, 5] = -p[i, 5]
                    p[5, i] = -p[5, i]
            mean[k, 2] = (mean[k, 2] % TWO_PI) - math.pi
        # Turn-rate damping: pseudo-measurement ω = 0 with variance `damping_variance`.
        gain_den = p[6, 6] + damping_variance
        innovation = -mean[k, 6]
        for i in range(7):
            col[i] = p[i, 6]
        for i in range(7):
            mean[k, i] += col[i] / gain_den * innovation
        for i in range(7):  # P −= c cᵀ / g: c_i c_j = c_j c_i exactly, so each product and division once
            for j in range(i, 7):
                t = col[i] * col[j] / gain_den
                p[i, j] -= t
                if j != i:
                    p[j, i] -= t
        mean[k, 2] = wrap_angle(mean[k, 2])


@njit(cache=True)
def predict_ahead(mean: FloatArray, cov: FloatArray, future_ego: FloatArray, dt: float, q2dt: FloatArray,
                  damping_variance: float) -> None:
    """Predict copies of objects through ``len(future_ego)`` steps, re-orienting after each (in place)."""
    alive = np.ones(mean.shape[0], np.bool_)
    for h in range(future_ego.shape[0]):
        predict(mean, cov, alive, dt, q2dt, damping_variance)
        reorient(mean, cov, alive, future_ego[h])


@njit(cache=True)
def predict_rows_ahead(mean: FloatArray, cov: FloatArray, rows: np.ndarray, future_ego: FloatArray,
                       heading_scale: float, dt: float, q2dt: FloatArray, damping_variance: float) -> FloatArray:
    """``(n, 5)`` boxes of objects ``rows`` predicted through ``future_ego`` (copies; the state is not touched).

    The heading row and column of each copied covariance are scaled by ``heading_scale`` first (so the
    heading variance by its square), then :func:`predict_ahead`; half sizes are reported as absolute values.
    """
    n = rows.shape[0]
    m = np.empty((n, 7))
    p = np.empty((n, 7, 7))
    for a in range(n):
        m[a] = mean[rows[a]]
        p[a] = cov[rows[a]]
        for j in range(7):
            p[a, 2, j] *= heading_scale
        for i in range(7):
            p[a, i, 2] *= heading_scale
    predict_ahead(m, p, future_ego, dt, q2dt, damping_variance)
    out = np.empty((n, 5))
    for a in range(n):
        for j in range(5):
            out[a, j] = abs(m[a, j]) if j >= 3 else m[a, j]
    return out


@njit(cache=True)
def peak_nll_of_doubled_noise(r: FloatArray) -> FloatArray:
    """NLL at the peak of a Gaussian with covariance 2R, per detection (the "new or false" density)."""
    out = np.empty(r.shape[0])
    doubled = np.empty((5, 5))
    chol = np.empty((5, 5))
    for b in range(r.shape[0]):
        for i in range(5):
            for j in range(5):
                doubled[i, j] = 2.0 * r[b, i, j]
        lapack.cholesky_into(doubled, chol)
        logdet = 0.0
        for i in range(5):
            logdet += 2.0 * math.log(chol[i, i])
        out[b] = 0.5 * (logdet + 5.0 * LOG_2PI)
    return out


@njit(cache=True)
def birth(mean: FloatArray, cov: FloatArray, slots: np.ndarray, z: FloatArray, r: FloatArray,
          speed_variance: float, turn_variance: float) -> None:
    """New objects at detections ``z``: mean (z, v = 0, ω = 0), covariance blockdiag(R, Var v, Var ω)."""
    for a in range(slots.shape[0]):
        k = slots[a]
        mean[k, :] = 0.0
        mean[k, :5] = z[a]
        cov[k, :, :] = 0.0
        cov[k, :5, :5] = r[a]
        cov[k, 5, 5] = speed_variance
        cov[k, 6, 6] = turn_variance


@njit(cache=True)
def position_spread(cov: FloatArray) -> FloatArray:
    """Largest standard deviation of each object's x-y position (principal axis), m."""
    out = np.empty(cov.shape[0])
    for k in range(cov.shape[0]):
        a, b, c = cov[k, 0, 0], cov[k, 1, 1], cov[k, 0, 1]
        out[k] = math.sqrt(max((a + b + math.hypot(a - b, 2.0 * c)) / 2.0, 0.0))
    return out


@njit(cache=True)
def _angle_residual(d: float, tolerance: float) -> tuple[float, bool]:
    """Heading residual with flip handling: (residual, flipped)."""
    if d > math.pi + tolerance:
        return d - TWO_PI, False
    if d < -math.pi - tolerance:
        return d + TWO_PI, False
    if d > math.pi - tolerance:
        return d - math.pi, True
    if d < -math.pi + tolerance:
        return d + math.pi, True
    return d, False


@njit(cache=True)
def pair_factor(mean: FloatArray, cov: FloatArray, k: int, z: FloatArray, r: FloatArray, b: int, work: FloatArray,
                gate2: float, flip_tolerance: float) -> tuple[bool, bool, float]:
    """The first half of :func:`pair_nll`: (gated, flipped, log det S) of detection ``z[b]`` and object slot ``k``.

    Leaves the residual in ``work[3, 0]`` and, unless gated, the Cholesky factor of S in ``work[1]``
    (``np.linalg.cholesky``'s own LAPACK call, :mod:`.lapack`) for :func:`pair_quadratic`.
    """
    d = work[3, 0]
    for i in range(5):
        d[i] = z[b, i] - mean[k, i]
    d[2], flipped = _angle_residual(d[2], flip_tolerance)
    for i in range(5):
        if d[i] * d[i] > gate2 * (cov[k, i, i] + r[b, i, i]):
            return True, flipped, 0.0
    s, chol = work[0], work[1]
    for i in range(5):
        for j in range(5):
            s[i, j] = cov[k, i, j] + r[b, i, j]
    lapack.cholesky_into(s, chol)
    logdet = 0.0
    for i in range(5):
        logdet += 2.0 * math.log(chol[i, i])
    return False, flipped, logdet


@njit(cache=True)
def pair_nll_floor(logdet: float, flipped: bool, flip_cost: float) -> float:
    """:func:`pair_nll` without its quadratic term dᵀS⁻¹d ≥ 0, summed in the same order: a lower bound of
    the computed NLL (IEEE rounding is monotone, so dropping a non-negative term cannot raise the sum)."""
    return 0.5 * (logdet + 5.0 * LOG_2PI + (flip_cost if flipped else 0.0))


@njit(cache=True)
def pair_quadratic(work: FloatArray, pivots: np.ndarray, logdet: float, flipped: bool, flip_cost: float) -> float:
    """The second half of :func:`pair_nll` after :func:`pair_factor`: solve L y = d (``np.linalg.solve``'s LAPACK
    call) and the NLL 0.5 (y·y + log det S + 5 log 2π + flip cost)."""
    y = work[3, 1]
    lapack.solve_vector_into(work[1], work[3, 0], work[2], pivots, y)
    return 0.5 * (np.dot(y, y) + logdet + 5.0 * LOG_2PI + (flip_cost if flipped else 0.0))


@njit(cache=True)
def pair_nll(mean: FloatArray, cov: FloatArray, k: int, z: FloatArray, r: FloatArray, b: int, work: FloatArray,
             pivots: np.ndarray, gate2: float, flip_tolerance: float, flip_cost: float) -> float:
    """NLL of detection ``z[b]`` (noise ``r[b]``) for object slot ``k``, or :data:`GATED`.

    ``work (4, 5, 5)`` and ``pivots (5,)`` of :data:`.lapack.F_INT` are scratch: the innovation covariance,
    its Cholesky factor, LAPACK's copy, and the residual and whitened residual in ``work[3]``
    (:func:`pair_factor`, then :func:`pair_quadratic`).
    """
    gated, flipped, logdet = pair_factor(mean, cov, k, z, r, b, work, gate2, flip_tolerance)
    if gated:
        return GATED
    return pair_quadratic(work, pivots, logdet, flipped, flip_cost)


@njit(cache=True)
def nll_matrix(mean: FloatArray, cov: FloatArray, rows: np.ndarray, z: FloatArray, r: FloatArray,
               gate2: float, flip_tolerance: float, flip_cost: float) -> FloatArray:
    """Negative log-likelihood of each detection for each object in ``rows`` (SPEC §1.3).

    Gated pairs (any component with d² > gate²·(P_ii + R_ii)) get :data:`GATED`.
    """
    n, m = rows.shape[0], z.shape[0]
    out = np.empty((n, m))
    work = np.empty((4, 5, 5))
    pivots = np.empty(5, lapack.F_INT)
    for a in range(n):
        for b in range(m):
            out[a, b] = pair_nll(mean, cov, rows[a], z, r, b, work, pivots, gate2, flip_tolerance, flip_cost)
    return out


@njit(cache=True)
def _update_scratch() -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, np.ndarray]:
    """The scratch of :func:`_update_one`, allocated once per call of :func:`update` / :func:`update_pairs`."""
    return (np.empty(5), np.empty((5, 7)), np.empty((5, 5)), np.empty((5, 5)), np.empty((7, 5)),
            np.empty(5, lapack.F_INT))


@njit(cache=True)
def _update_one(mean: FloatArray, cov: FloatArray, k: int, z: FloatArray, r: FloatArray, b: int,
                work: tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, np.ndarray],
                flip_tolerance: float) -> None:
    """Kalman update of object slot ``k`` with detection ``z[b]`` (noise ``r[b]``).

    ``work`` is C-ordered scratch (:func:`_update_scratch`): the residual ``(5,)``, H P ``(5, 7)``, S and
    LAPACK's copy of it ``(5, 5)``, the gain ``(7, 5)`` and the pivots. The gain is
    ``np.linalg.solve``'s own LAPACK call (:mod:`.lapack`), and the products stay numba's matrix products on
    C-ordered arrays of the same shapes, so every bit is as with the numpy expressions.
    """
    p = cov[k]
    d, top, s, lapack_work, gain, pivots = work  # gain (7, 5) = P Hᵀ S⁻¹ (S symmetric): LAPACK's (5, 7) solution
    for i in range(5):
        d[i] = z[b, i] - mean[k, i]
    dth = (d[2] + math.pi) % TWO_PI - math.pi
    if dth > math.pi - flip_tolerance:
        dth -= math.pi
    elif dth < -math.pi + flip_tolerance:
        dth += math.pi
    d[2] = dth
    for i in range(5):
        for j in range(7):
            top[i, j] = p[i, j]
    for i in range(5):
        for j in range(5):
            s[i, j] = top[i, j] + r[b, i, j]
    lapack.solve_into(s, top, lapack_work, pivots, gain)
    mean[k] += gain @ d
    correction = gain @ top
    for i in range(7):
        for j in range(7):
            p[i, j] = p[i, j] - correction[i, j]
    for i in range(7):  # 0.5 (P + Pᵀ)
        for j in range(i, 7):
            sym = 0.5 * (p[i, j] + p[j, i])
            p[i, j] = sym
            p[j, i] = sym
    for i in (3, 4):  # a negative half size: take its absolute value and flip its correlations
        if mean[k, i] < 0:
            mean[k, i] = -mean[k, i]
            for j in range(7):
                if j != i:
                    cov[k, i, j] = -cov[k, i, j]
                    cov[k, j, i] = -cov[k, j, i]
    mean[k, 2] = wrap_angle(mean[k, 2])


@njit(cache=True)
def update(mean: FloatArray, cov: FloatArray, rows: np.ndarray, z: FloatArray, r: FloatArray,
           flip_tolerance: float) -> None:
    """Kalman update of object ``rows[i]`` with detection ``z[i]`` (H = [I5 0]), in place (SPEC §1.3)."""
    work = _update_scratch()
    for a in range(rows.shape[0]):
        _update_one(mean, cov, rows[a], z, r, a, work, flip_tolerance)


@njit(cache=True)
def update_pairs(mean: FloatArray, cov: FloatArray, rows: np.ndarray, cols: np.ndarray, z: FloatArray, r: FloatArray,
                 flip_tolerance: float) -> None:
    """:func:`update` of object ``rows[i]`` with detection ``z[cols[i]]``, reading the detections in place."""
    work = _update_scratch()
    for a in range(rows.shape[0]):
        _update_one(mean, cov, rows[a], z, r, cols[a], work, flip_tolerance)


@njit(cache=True)
def kill_invalid(mean: FloatArray, cov: FloatArray, exist: FloatArray) -> None:
    """Delete (existence 0) objects whose state left the plausible range (the authors' assertion, SPEC §1.2)."""
    for k in range(mean.shape[0]):
        if exist[k] <= 0.0:
            continue
        x = mean[k]
        p = cov[k]
        bad = not (-30.0 < x[0] < 100.0 and abs(x[1]) < 100.0 and 0.0 < x[3] < 20.0 and 0.0 < x[4] < 20.0)
        bad = bad or not (p[0, 0] < 400.0 and p[1, 1] < 400.0 and p[2, 2] < 2.5 and p[3, 3] < 36.0
                          and p[4, 4] < 20.0)
        for i in range(7):
            if not p[i, i] > 0.0 or not math.isfinite(x[i]):
                bad = True
        if bad:
            exist[k] = 0.0


@njit(cache=True)
def predict_slots(mean: FloatArray, cov: FloatArray, exist: FloatArray, ego: FloatArray, dt: float, q2dt: FloatArray,
                  damping_variance: float) -> None:
    """:func:`reorient` then :func:`predict` of every live slot (existence > 0), in one call (issue 17)."""
    alive = exist > 0
    reorient(mean, cov, alive, ego)
    predict(mean, cov, alive, dt, q2dt, damping_variance)


@njit(cache=True)
def check_slots(mean: FloatArray, cov: FloatArray, exist: FloatArray, recycle_std: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`kill_invalid`, then (live slots ascending, ``(K,)`` live slots whose :func:`position_spread` >
    ``recycle_std``): the objects to keep and those too uncertain to track, in one call (issue 17)."""
    kill_invalid(mean, cov, exist)
    spread = position_spread(cov)
    recycle = np.zeros(exist.shape[0], np.bool_)
    n = 0
    for k in range(exist.shape[0]):
        if exist[k] > 0:
            n += 1
            recycle[k] = spread[k] > recycle_std
    live = np.empty(n, np.int64)
    n = 0
    for k in range(exist.shape[0]):
        if exist[k] > 0:
            live[n] = k
            n += 1
    return live, recycle


def scale_position(mean: FloatArray, cov: FloatArray, scale: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Copies of ``mean (K, 7)``, ``cov (K, 7, 7)`` with the position multiplied by ``scale (K,)``.

    The camera's range bias b (fusion, SPEC §5.1) makes a detection of an object at p appear at
    b·p: comparing detections with b·p (covariance J P Jᵀ, J = diag(b, b, 1, …)) is the linear
    measurement model z = b·p + noise.
    """
    b = np.asarray(scale, np.float64)
    mean = mean.copy()
    cov = cov.copy()
    mean[:, :2] *= b[:, None]
    cov[:, :2, :] *= b[:, None, None]
    cov[:, :, :2] *= b[:, None, None]
    return mean, cov


def unscale_measurement(z: FloatArray, r: FloatArray, scale: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Measurements ``z (N, 5)`` and noise ``r (N, 5, 5)`` with their position divided by ``scale (N,)``.

    z = b·p + w is the same update as z/b = p + w/b, so a biased camera detection updates its
    object through the ordinary H = [I5 0] filter.
    """
    b = np.asarray(scale, np.float64)
    z = z.copy()
    r = r.copy()
    z[:, :2] /= b[:, None]
    r[:, :2, :] /= b[:, None, None]
    r[:, :, :2] /= b[:, None, None]
    return z, r
