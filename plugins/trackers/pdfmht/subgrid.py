"""An object's position distribution over the 5 × 5 tiles around it (SPEC §1.6 `mapNormal2Subgrid`).

Why: three parts of PDFMHT need "how much of this object lies in each tile": the object's
visibility (Σ tile probability × tile visibility, SPEC §1.6), recycling an object that became too
uncertain back into the occupancy grid (SPEC §1.2), and the tile scores of the track-before-detect
mode (SPEC §6). A 5 × 5 window (±6 m) is enough because objects are recycled once their largest
position standard deviation exceeds 8 m.

Method (the authors'): rotate the x-y Gaussian to its principal axes, where it factorises; take
per-axis tile masses from differences of a logistic approximation of the normal CDF,
Φ(t) ≈ 1 / (1 + exp(−0.07056 t³ − 1.5976 t)); normalise each axis to mass 1 inside the window (so
the window always holds the whole object, which is what recycling needs); then rotate the 5 × 5
table back by bilinear interpolation. The rotation is exact for the mean but smears the table
slightly, and it can push mass out of the window corners (sum < 1) or, by interpolation, create
a little (sum > 1, then renormalised to 1).

Interpretations, where the SPEC and the authors' code leave room
----------------------------------------------------------------
* **Full window at the grid edges.** The authors clip the window to the grid before computing it,
  so an object near an edge has all of its mass on the grid tiles of a smaller window, which is
  also rotated about that smaller window's centre. Here the window is always the full 5 × 5 around
  the object's tile (a fixed ``(K, 5, 5)`` layout for vectorised callers); tiles off the grid are
  dropped by the consumers (:func:`object_visibility` counts them as visibility 0,
  :meth:`OccupancyGrid.add_mass` discards them). Inside the grid away from edges both agree.
* **Objects off the grid.** The authors return an empty window (no visibility, no recycled mass).
  Here the window is computed anyway and only its on-grid part is used, which is the same result
  when the window lies entirely off the grid.
* **Uniform fallback.** When an axis has inside mass < 1e−10 the *whole* table becomes uniform
  (1/25 per tile) and is then rotated back like any other table, as in the authors' code. With a
  full window it cannot trigger: the mean lies in the centre tile, so its rotation about the window
  centre stays inside the window and each axis keeps at least about half its mass. It only fired
  in the authors' code for windows clipped at the grid edge; it is kept as a guard.
* **Degenerate principal axes.** The authors' eigenvector formula (λ₁ − σ_yy, σ_xy) is 0/0 when
  σ_xy = 0 and σ_xx ≤ σ_yy (NaN in their code, e.g. for an isotropic covariance). Here the better
  conditioned of the two equivalent formulas, (λ₁ − σ_yy, σ_xy) and (σ_xy, λ₁ − σ_xx), is used,
  and an isotropic covariance takes the x axis. Variances are floored at 1e−12 m² so that a
  singular covariance gives a point mass, not NaN. σ_xy is taken as the mean of the two
  off-diagonal entries.
* **Interpolation.** cv2's bilinear warp quantises weights to 1/32; exact float weights are used.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from framework.geometry.grid import GridSpec

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Window side in tiles (the authors' ``subsize = 2``: the centre tile ± 2).
SUBGRID = 5
_HALF = SUBGRID // 2
#: Below this inside mass on an axis the table becomes uniform (authors' threshold).
_MIN_INSIDE = 1e-10
_MIN_VARIANCE = 1e-12


@njit(cache=True, error_model="numpy")
def _approx_cdf(t: float) -> float:
    """Logistic approximation of the standard normal CDF (max error ≈ 1.4e−4)."""
    return 1.0 / (1.0 + math.exp(-0.07056 * t * t * t - 1.5976 * t))


@njit(cache=True, error_model="numpy")
def _axis_masses(lo: float, tile: float, mean: float, std: float, out: NDArray) -> bool:
    """Masses of N(mean, std²) on the SUBGRID tiles starting at ``lo``, normalised to sum 1.

    Writes ``out[1 : SUBGRID + 1]`` (``out`` is padded by one zero on each side). Returns False
    when the inside mass is below the fallback threshold.
    """
    inv_std = 1.0 / std
    t = (lo - mean) * inv_std
    step = tile * inv_std
    prev = _approx_cdf(t)
    first = prev
    for a in range(SUBGRID):
        cur = _approx_cdf(t + step * (a + 1))
        out[a + 1] = cur - prev
        prev = cur
    inside = prev - first
    if inside < _MIN_INSIDE:
        return False
    scale = 1.0 / inside
    for a in range(SUBGRID):
        out[a + 1] *= scale
    return True


@njit(cache=True, error_model="numpy")
def _principal_axes(vx: float, vy: float, cxy: float) -> tuple[float, float, float, float]:
    """Principal axes of [[vx, cxy], [cxy, vy]]: unit eigenvector (c, s) of λ₁ ≥ λ₂, and the two standard deviations."""
    half_trace = 0.5 * (vx + vy)
    det = vx * vy - cxy * cxy
    root = math.sqrt(max(half_trace * half_trace - det, 0.0))
    lam1 = half_trace + root
    lam2 = 2.0 * half_trace - lam1
    # both rows of (Σ − λ₁I) give an eigenvector; take the better conditioned one
    ex, ey = lam1 - vy, cxy
    fx, fy = cxy, lam1 - vx
    norm = math.hypot(ex, ey)
    norm_f = math.hypot(fx, fy)
    if norm_f > norm:
        ex, ey, norm = fx, fy, norm_f
    if norm <= 1e-12 * (abs(vx) + abs(vy)) or norm == 0.0:
        c, s = 1.0, 0.0  # isotropic: any axis will do
    else:
        c = ex / norm
        s = ey / norm
    return c, s, math.sqrt(max(lam1, _MIN_VARIANCE)), math.sqrt(max(lam2, _MIN_VARIANCE))


@njit(cache=True, error_model="numpy")
def _rotate_back(table: NDArray, c: float, s: float, out: NDArray) -> None:
    """``out(u, w) = table(R(−φ)·(u, w))`` about the window centre, bilinear, 0 outside; mass capped at 1."""
    mid = (SUBGRID - 1) / 2.0
    total = 0.0
    for a in range(SUBGRID):
        u = a - mid
        for b in range(SUBGRID):
            w = b - mid
            fu = c * u + s * w + mid + 1.0  # + 1: padded index, always > 0
            fw = -s * u + c * w + mid + 1.0
            u0 = int(fu)
            w0 = int(fw)
            tu = fu - u0
            tw = fw - w0
            acc = (1.0 - tu) * ((1.0 - tw) * table[u0, w0] + tw * table[u0, w0 + 1]) + tu * (
                (1.0 - tw) * table[u0 + 1, w0] + tw * table[u0 + 1, w0 + 1]
            )
            out[a, b] = acc
            total += acc
    if total > 1.0:
        scale = 1.0 / total
        for a in range(SUBGRID):
            for b in range(SUBGRID):
                out[a, b] *= scale


@njit(cache=True, error_model="numpy")
def subgrid_kernel(
    mean: NDArray, cov: NDArray, rows: NDArray, x0: float, y0: float, tile: float, centre: NDArray, probs: NDArray
) -> None:
    """Fill ``centre (n, 2)``, ``probs (n, 5, 5)`` of the Gaussians ``rows`` of ``mean (K, 2+)``, ``cov (K, 2+, 2+)``.
    """
    # axis masses and the principal-frame table carry a one-cell zero border, so the bilinear
    # back-rotation needs no bounds checks: a source index lies within mid ± 2√2 ⊂ (−1, 5)
    mx_ = np.zeros(SUBGRID + 2)
    my_ = np.zeros(SUBGRID + 2)
    table = np.zeros((SUBGRID + 2, SUBGRID + 2))
    for row in range(rows.shape[0]):
        k = rows[row]
        mx = mean[k, 0]
        my = mean[k, 1]
        vx = cov[k, 0, 0]
        vy = cov[k, 1, 1]
        cxy = 0.5 * (cov[k, 0, 1] + cov[k, 1, 0])
        ci = math.floor((mx - x0) / tile)
        cj = math.floor((my - y0) / tile)
        centre[row, 0] = ci
        centre[row, 1] = cj
        c, s, std1, std2 = _principal_axes(vx, vy, cxy)
        # window geometry (metres): lower corner and centre
        lo_x = x0 + tile * (ci - _HALF)
        lo_y = y0 + tile * (cj - _HALF)
        gx = lo_x + tile * SUBGRID * 0.5
        gy = lo_y + tile * SUBGRID * 0.5
        # mean in the principal frame, rotated about the window centre
        dx = mx - gx
        dy = my - gy
        rx = c * dx + s * dy + gx
        ry = -s * dx + c * dy + gy
        ok = _axis_masses(lo_x, tile, rx, std1, mx_)
        if ok:
            ok = _axis_masses(lo_y, tile, ry, std2, my_)
        if ok:
            for a in range(1, SUBGRID + 1):
                for b in range(1, SUBGRID + 1):
                    table[a, b] = mx_[a] * my_[b]
        else:
            for a in range(1, SUBGRID + 1):
                for b in range(1, SUBGRID + 1):
                    table[a, b] = 1.0 / (SUBGRID * SUBGRID)
        _rotate_back(table, c, s, probs[row])


def gaussian_to_subgrid(mean: ArrayLike, cov: ArrayLike, spec: GridSpec) -> tuple[IntArray, FloatArray]:
    """Map x-y Gaussians onto the 5 × 5 tiles around each mean's tile (SPEC §1.6).

    Parameters
    ----------
    mean
        ``(K, 2)`` BEV x, y [m].
    cov
        ``(K, 2, 2)`` position covariance [m²] (the x-y block of the object covariance).
    spec
        Tile geometry.

    Returns
    -------
    centre_idx
        ``(K, 2)`` int64 tile of each mean (may be off the grid).
    probs
        ``(K, 5, 5)`` float64; ``probs[k, a, b]`` is the probability of tile
        ``centre_idx[k] + (a − 2, b − 2)``. Each table is non-negative and sums to at most 1
        (less when the back-rotation pushed mass out of the window corners).
    """
    mean = np.ascontiguousarray(mean, dtype=np.float64).reshape(-1, 2)
    cov = np.ascontiguousarray(cov, dtype=np.float64).reshape(-1, 2, 2)
    if len(cov) != len(mean):
        raise ValueError(f"gaussian_to_subgrid: {len(mean)} means but {len(cov)} covariances")
    centre = np.empty((len(mean), 2), dtype=np.int64)
    probs = np.empty((len(mean), SUBGRID, SUBGRID))
    if len(mean):
        subgrid_kernel(mean, cov, np.arange(len(mean)), float(spec.x0), float(spec.y0), float(spec.tile), centre,
                        probs)
    return centre, probs


def slot_subgrid(mean: NDArray, cov: NDArray, rows: NDArray, spec: GridSpec) -> tuple[IntArray, FloatArray]:
    """:func:`gaussian_to_subgrid` of the objects ``rows`` of the tracker's ``mean (K, 7)`` and ``cov (K, 7, 7)``,
    read in place (no copies of the x-y blocks; issue 17)."""
    centre = np.empty((len(rows), 2), dtype=np.int64)
    probs = np.empty((len(rows), SUBGRID, SUBGRID))
    if len(rows):
        subgrid_kernel(mean, cov, rows, float(spec.x0), float(spec.y0), float(spec.tile), centre, probs)
    return centre, probs


@njit(cache=True)
def visibility_kernel(centre: NDArray, probs: NDArray, vis: NDArray, rows: NDArray, out: NDArray) -> None:
    nx, ny = vis.shape
    for k in range(centre.shape[0]):
        acc = 0.0
        for a in range(SUBGRID):
            ii = centre[k, 0] + a - _HALF
            if ii < 0 or ii >= nx:
                continue
            for b in range(SUBGRID):
                jj = centre[k, 1] + b - _HALF
                if 0 <= jj < ny:
                    acc += probs[k, a, b] * vis[ii, jj]
        out[rows[k]] = min(1.0, acc)


def object_visibility(centre_idx: ArrayLike, probs: ArrayLike, tile_visibility: ArrayLike) -> FloatArray:
    """``(K,)`` probability that each object would be seen: min(1, Σ tile_prob · tile_visibility).

    SPEC §1.6 "Object visibility". Window tiles off the grid count as visibility 0 (nothing is
    detected there), so an object near the edge is partly invisible.
    """
    centre = np.ascontiguousarray(centre_idx, dtype=np.int64).reshape(-1, 2)
    probs = np.ascontiguousarray(probs, dtype=np.float64)
    vis = np.ascontiguousarray(tile_visibility, dtype=np.float64)
    if probs.shape != (len(centre), SUBGRID, SUBGRID) or vis.ndim != 2:
        raise ValueError(f"object_visibility: centres {centre.shape}, probs {probs.shape}, tiles {vis.shape}")
    out = np.empty(len(centre))
    if len(centre):
        visibility_kernel(centre, probs, vis, np.arange(len(centre)), out)
    return out


def slot_visibility(centre: IntArray, probs: FloatArray, tile_visibility: FloatArray, rows: NDArray,
                    capacity: int) -> FloatArray:
    """``(capacity,)``: :func:`object_visibility` of the objects ``rows`` (of :func:`slot_subgrid`) at their slots,
    0 elsewhere."""
    out = np.zeros(capacity)
    if len(rows):
        visibility_kernel(centre, probs, tile_visibility, rows, out)
    return out
