"""Per-tile ground planes from one lidar sweep (SPEC §1.6 "Ground", §1.11).

Why per tile: the occlusion model asks how high each laser passes above the road at a tile, and
the VoxelJones features are heights above the road; KITTI roads are neither flat nor level over
60 m, so a single plane would misplace beams by tens of centimetres far away. The authors fit one
plane per 6 m "supertile" with a few robust refits, in two staggered layers, and let every 3 m
tile take the better of the two supertiles covering it; tiles with no acceptable fit copy a
neighbour's plane.

Frame convention: the input points are in the project's BEV frame (x forward, y left, z up,
origin at the camera; :func:`framework.lidar.points.velodyne_to_bev`), where the ground lies near
z = −1.65. That is the authors' v2 convention, so the preselection keeps its −1.65 term
(:data:`PRESELECT_OFFSET`); v1/VoxelJones shift z by +1.65 and use 0 instead.

Plane format, as saved by the authors (``(20, 32, 4)`` per frame): ``(a, b, c, d)`` with unit
normal and c > 0; height above ground = a·x + b·y + c·z − d; ground elevation at (x, y) =
(d − a·x − b·y) / c (SPEC writes it without the division by c, which is ≥ 0.99 for accepted
planes; we divide, the exact value).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from framework.errors import InputError

if TYPE_CHECKING:  # only the attributes are used: framework code does not import plugins at run time
    from plugins.trackers.pdfmht.grid import GridSpec

FloatArray = NDArray[np.float64]

#: Camera height above the road [m]: flat ground is z = −CAMERA_HEIGHT in the BEV frame.
CAMERA_HEIGHT = 1.65
#: Preselection z − 0.1·(|y| + x) < 0.5·√1.04 + PRESELECT_OFFSET (SPEC §1.6; −1.65 in v2).
PRESELECT_OFFSET = -CAMERA_HEIGHT
PRESELECT_SLOPE = 0.1
PRESELECT_BASE = 0.5 * math.sqrt(1.04)
#: Fewest points for a supertile to be fitted, and fewest inliers for a fit to be accepted.
MIN_POINTS = 100
MIN_INLIERS = 100
#: Height histogram bin [m] of the initial plane.
HIST_BIN = 0.3
#: Inlier band [m] (|height| < INLIER), also the "below the plane" threshold.
INLIER = 0.15
#: Number of PCA refits.
N_ITERATIONS = 8
#: Steepest accepted normal: normal_z ≥ 1 / (1 + 0.1²) (SPEC §1.6).
MIN_NORMAL_Z = 1.0 / (1.0 + 0.1**2)
#: Largest accepted fraction of points more than INLIER below the plane.
MAX_BELOW = 0.1
#: Distance-transform penalties of an edge and a diagonal neighbour.
EDGE_PENALTY = 1.0
DIAGONAL_PENALTY = 1.5


def flat_ground(spec: GridSpec, height: float = -CAMERA_HEIGHT) -> FloatArray:
    """``(nx, ny, 4)`` planes of level ground at elevation ``height`` (SPEC §1.11 without lidar).

    The default is the v2 plane (0, 0, 1, −1.65): the camera 1.65 m above a flat road.
    """
    out = np.zeros((*spec.shape, 4))
    out[..., 2] = 1.0
    out[..., 3] = float(height)
    return out


def ground_height(planes: ArrayLike, spec: GridSpec, xy: ArrayLike) -> FloatArray:
    """``(N,)`` ground elevation (d − a·x − b·y) / c at BEV positions ``xy (N, 2)``.

    Each position uses the plane of its tile; positions outside the grid use the nearest edge
    tile (its plane extrapolated), because callers such as the occlusion model evaluate tile
    corners that lie on the grid's outer edge.
    """
    planes = np.asarray(planes, dtype=np.float64)
    if planes.shape != (*spec.shape, 4):
        raise InputError(None, f"ground planes must have shape {(*spec.shape, 4)}, got {planes.shape}")
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    idx = spec.tile_of(xy)
    i = np.clip(idx[:, 0], 0, spec.nx - 1)
    j = np.clip(idx[:, 1], 0, spec.ny - 1)
    p = planes[i, j]
    return (p[:, 3] - p[:, 0] * xy[:, 0] - p[:, 1] * xy[:, 1]) / p[:, 2]


def fit_ground(points_bev: ArrayLike, spec: GridSpec) -> FloatArray:
    """``(nx, ny, 4)`` ground plane of every tile from one sweep (SPEC §1.6 "Ground").

    Steps (SPEC §1.6):

    1. Preselection: keep points inside the grid with
       z − 0.1·(|y| + x) < 0.5·√1.04 − 1.65 (a cone that opens with distance, so sloped roads far
       away survive while near obstacles are cut).
    2. Two layers of 6 m supertiles (2×2 tiles): layer 0 starts at tile 0, layer 1 is offset by
       one tile in x and y. Only whole supertiles inside the grid are used, so layer 1 has
       (nx − 1) // 2 × (ny − 1) // 2 of them and the outermost tile rows/columns are covered by
       layer 0 only (our reading: SPEC does not say how the offset layer treats the grid edge).
    3. Per supertile with at least 100 points: see :func:`_fit_supertile`.
    4. Each tile takes the higher-scoring accepted supertile of the (up to) two covering it
       (layer 0 on ties).
    5. Tiles without an accepted plane copy the plane of the nearest fitted tile by a two-pass
       chamfer distance transform (forward over the previous row and the left neighbour with
       penalties 1 for edge and 1.5 for diagonal neighbours, then the mirrored backward pass).
    6. If no tile is fitted at all, the flat v2 plane (:func:`flat_ground`).

    Parameters
    ----------
    points_bev
        ``(M, ≥3)`` points in the BEV frame (ground near z = −1.65).
    spec
        Tile grid.
    """
    pts = np.asarray(points_bev, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] < 3:
        raise InputError(None, f"fit_ground expects (M, 3) BEV points, got shape {pts.shape}")
    pts = np.ascontiguousarray(pts[:, :3])
    settings = np.array([spec.x0, spec.y0, spec.tile, PRESELECT_SLOPE, PRESELECT_BASE + PRESELECT_OFFSET,
                         HIST_BIN, INLIER, MIN_NORMAL_Z, MAX_BELOW, EDGE_PENALTY, DIAGONAL_PENALTY])
    planes = np.zeros((spec.nx, spec.ny, 4))
    any_fit = _fit_ground_kernel(pts, spec.nx, spec.ny, settings, MIN_POINTS, MIN_INLIERS, N_ITERATIONS, planes)
    if not any_fit:
        return flat_ground(spec)
    return planes


@njit(cache=True, error_model="numpy")
def _smallest_eigenvector(cov: NDArray) -> tuple[float, float, float]:
    """Unnormalised eigenvector of the smallest eigenvalue of a symmetric 3×3 matrix (the PCA normal).

    Closed form instead of LAPACK: thousands of 3×3 problems per sweep, where a LAPACK call's
    overhead dominates. Eigenvalues by the trigonometric formula; the eigenvector is the largest
    cross product of two rows of ``cov − λ·I`` (those rows span the plane orthogonal to it).
    """
    a00, a01, a02 = cov[0, 0], cov[0, 1], cov[0, 2]
    a11, a12, a22 = cov[1, 1], cov[1, 2], cov[2, 2]
    q = (a00 + a11 + a22) / 3.0
    p1 = a01 * a01 + a02 * a02 + a12 * a12
    p2 = (a00 - q) ** 2 + (a11 - q) ** 2 + (a22 - q) ** 2 + 2.0 * p1
    if p2 <= 1e-30:
        return 0.0, 0.0, 1.0  # isotropic: any direction; keep level
    p = math.sqrt(p2 / 6.0)
    b00, b11, b22 = (a00 - q) / p, (a11 - q) / p, (a22 - q) / p
    b01, b02, b12 = a01 / p, a02 / p, a12 / p
    det = b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02)
    r = min(max(det / 2.0, -1.0), 1.0)
    phi = math.acos(r) / 3.0
    lam = q + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)  # smallest eigenvalue
    r0x, r0y, r0z = a00 - lam, a01, a02
    r1x, r1y, r1z = a01, a11 - lam, a12
    r2x, r2y, r2z = a02, a12, a22 - lam
    c0 = (r0y * r1z - r0z * r1y, r0z * r1x - r0x * r1z, r0x * r1y - r0y * r1x)
    c1 = (r0y * r2z - r0z * r2y, r0z * r2x - r0x * r2z, r0x * r2y - r0y * r2x)
    c2 = (r1y * r2z - r1z * r2y, r1z * r2x - r1x * r2z, r1x * r2y - r1y * r2x)
    n0 = c0[0] ** 2 + c0[1] ** 2 + c0[2] ** 2
    n1 = c1[0] ** 2 + c1[1] ** 2 + c1[2] ** 2
    n2 = c2[0] ** 2 + c2[1] ** 2 + c2[2] ** 2
    if n0 >= n1 and n0 >= n2:
        return c0
    if n1 >= n2:
        return c1
    return c2


@njit(cache=True, error_model="numpy")
def _fit_supertile(sub: NDArray, settings: NDArray, min_inliers: int, n_iterations: int, out: NDArray) -> float:
    """Fit one supertile's points ``sub (n, 3)``; write its plane into ``out (4,)``; return the score.

    Returns −1 when the fit is rejected. Steps (SPEC §1.6):

    1. Initial level plane at the centre of the lowest 0.3 m height bin (bins from min z) whose
       count exceeds half the fullest bin's; with a single bin, at min(max z, min z + 0.15).
       Starting low matters: the fullest bin may be a car or a wall, the road is the lowest
       well-populated layer.
    2. ``n_iterations`` refits: take the inliers (|height| < 0.15 m) of the current plane and
       refit by PCA (normal = eigenvector of the smallest covariance eigenvalue, flipped up,
       through the inlier mean); stop when the refit is steeper than normal_z < 1/(1 + 0.1²) or
       has fewer than 3 inliers. Every plane tried (the initial one and each refit) is counted,
       and the one with the most inliers is kept (on ties the later one: a refit with as many
       inliers fits them better, e.g. a tilted road whose points all lie within 0.15 m of level).
    3. Accept if fewer than 10 % of the points lie more than 0.15 m below it (a plane floating
       above the road, e.g. on car roofs, has many) and it has more than ``min_inliers``
       inliers. Score = inliers · (1 − below fraction).
    """
    bin_size, inlier, min_nz, max_below = settings[5], settings[6], settings[7], settings[8]
    n = sub.shape[0]
    zmin = math.inf
    zmax = -math.inf
    for k in range(n):
        zmin = min(zmin, sub[k, 2])
        zmax = max(zmax, sub[k, 2])
    n_bins = int((zmax - zmin) / bin_size) + 1
    if n_bins == 1:
        h0 = min(zmax, zmin + 0.5 * bin_size)
    else:
        counts = np.zeros(n_bins, dtype=np.int64)
        for k in range(n):
            counts[min(int((sub[k, 2] - zmin) / bin_size), n_bins - 1)] += 1
        top = counts.max()
        first = 0
        for b in range(n_bins):
            if 2 * counts[b] > top:
                first = b
                break
        h0 = zmin + bin_size * (first + 0.5)
    a, b_, c, d = 0.0, 0.0, 1.0, h0
    best = np.array([a, b_, c, d])
    best_in = -1
    best_below = 0
    cov = np.empty((3, 3))
    for it in range(n_iterations + 1):
        count = 0
        below = 0
        sx = sy = sz = 0.0
        sxx = sxy = sxz = syy = syz = szz = 0.0
        for k in range(n):
            x, y, z = sub[k, 0], sub[k, 1], sub[k, 2]
            h = a * x + b_ * y + c * z - d
            if h < -inlier:
                below += 1
            elif h < inlier and h > -inlier:
                count += 1
                sx += x
                sy += y
                sz += z
                sxx += x * x
                sxy += x * y
                sxz += x * z
                syy += y * y
                syz += y * z
                szz += z * z
        if count >= best_in:  # ties go to the later refit, the better least-squares fit
            best_in = count
            best_below = below
            best[0], best[1], best[2], best[3] = a, b_, c, d
        if it == n_iterations or count < 3:
            break
        mx, my, mz = sx / count, sy / count, sz / count
        cov[0, 0] = sxx / count - mx * mx
        cov[0, 1] = cov[1, 0] = sxy / count - mx * my
        cov[0, 2] = cov[2, 0] = sxz / count - mx * mz
        cov[1, 1] = syy / count - my * my
        cov[1, 2] = cov[2, 1] = syz / count - my * mz
        cov[2, 2] = szz / count - mz * mz
        na, nb, nc = _smallest_eigenvector(cov)
        norm = math.sqrt(na * na + nb * nb + nc * nc)
        if not norm > 0:
            break
        if nc < 0:
            norm = -norm
        na, nb, nc = na / norm, nb / norm, nc / norm
        if nc < min_nz:
            break
        a, b_, c = na, nb, nc
        d = a * mx + b_ * my + c * mz
    out[0], out[1], out[2], out[3] = best[0], best[1], best[2], best[3]
    ratio = best_below / n
    if ratio < max_below and best_in > min_inliers:
        return best_in * (1.0 - ratio)
    return -1.0


@njit(cache=True, error_model="numpy")
def _fit_layer(pts: NDArray, ti: NDArray, tj: NDArray, offset: int, nx: int, ny: int, settings: NDArray,
               min_points: int, min_inliers: int, n_iterations: int, planes: NDArray, scores: NDArray) -> None:
    """Fit every supertile of one layer (tiles offset + 2S, offset + 2S + 1); counting sort by supertile."""
    sx = (nx - offset) // 2
    sy = (ny - offset) // 2
    n = pts.shape[0]
    key = np.full(n, -1, dtype=np.int64)
    counts = np.zeros(sx * sy + 1, dtype=np.int64)
    for k in range(n):
        u = ti[k] - offset
        v = tj[k] - offset
        if u >= 0 and v >= 0:
            si = u // 2
            sj = v // 2
            if si < sx and sj < sy:
                key[k] = si * sy + sj
                counts[si * sy + sj + 1] += 1
    for s in range(sx * sy):
        counts[s + 1] += counts[s]
    order = np.empty(counts[sx * sy], dtype=np.int64)
    fill = counts[:-1].copy()
    for k in range(n):
        s = key[k]
        if s >= 0:
            order[fill[s]] = k
            fill[s] += 1
    sub = np.empty((n, 3))
    for s in range(sx * sy):
        lo, hi = counts[s], counts[s + 1]
        si = s // sy
        sj = s % sy
        scores[si, sj] = -1.0
        if hi - lo < min_points:
            continue
        m = hi - lo
        for q in range(m):
            k = order[lo + q]
            sub[q, 0], sub[q, 1], sub[q, 2] = pts[k, 0], pts[k, 1], pts[k, 2]
        scores[si, sj] = _fit_supertile(sub[:m], settings, min_inliers, n_iterations, planes[si, sj])


@njit(cache=True, error_model="numpy")
def _fit_ground_kernel(pts: NDArray, nx: int, ny: int, settings: NDArray, min_points: int, min_inliers: int,
                       n_iterations: int, planes: NDArray) -> bool:
    """Preselect, fit both layers, choose per tile and fill; write ``planes``; False if nothing fitted."""
    x0, y0, tile, slope, limit = settings[0], settings[1], settings[2], settings[3], settings[4]
    edge, diagonal = settings[9], settings[10]
    n = pts.shape[0]
    keep = np.empty(n, dtype=np.int64)
    m = 0
    for k in range(n):
        x, y, z = pts[k, 0], pts[k, 1], pts[k, 2]
        if z - slope * (abs(y) + x) >= limit:
            continue
        fi = math.floor((x - x0) / tile)
        fj = math.floor((y - y0) / tile)
        if fi >= 0 and fi < nx and fj >= 0 and fj < ny:
            keep[m] = k
            m += 1
    sel = np.empty((m, 3))
    ti = np.empty(m, dtype=np.int64)
    tj = np.empty(m, dtype=np.int64)
    for q in range(m):
        k = keep[q]
        sel[q, 0], sel[q, 1], sel[q, 2] = pts[k, 0], pts[k, 1], pts[k, 2]
        ti[q] = int(math.floor((pts[k, 0] - x0) / tile))
        tj[q] = int(math.floor((pts[k, 1] - y0) / tile))
    p0 = np.zeros((nx // 2, ny // 2, 4))
    s0 = np.full((nx // 2, ny // 2), -1.0)
    p1 = np.zeros(((nx - 1) // 2, (ny - 1) // 2, 4))
    s1 = np.full(((nx - 1) // 2, (ny - 1) // 2), -1.0)
    _fit_layer(sel, ti, tj, 0, nx, ny, settings, min_points, min_inliers, n_iterations, p0, s0)
    _fit_layer(sel, ti, tj, 1, nx, ny, settings, min_points, min_inliers, n_iterations, p1, s1)

    dist = np.full((nx, ny), math.inf)
    any_fit = False
    for i in range(nx):
        for j in range(ny):
            score = -1.0
            if i // 2 < p0.shape[0] and j // 2 < p0.shape[1] and s0[i // 2, j // 2] >= 0:
                score = s0[i // 2, j // 2]
                planes[i, j, :] = p0[i // 2, j // 2, :]
            if i >= 1 and j >= 1:
                u = (i - 1) // 2
                v = (j - 1) // 2
                if u < p1.shape[0] and v < p1.shape[1] and s1[u, v] > score:
                    score = s1[u, v]
                    planes[i, j, :] = p1[u, v, :]
            if score >= 0:
                dist[i, j] = 0.0
                any_fit = True
    if not any_fit:
        return False
    # two-pass chamfer transform: each unfitted tile copies the plane of its nearest fitted tile
    di = (-1, 0, -1, -1)
    dj = (0, -1, -1, 1)
    pen = (edge, edge, diagonal, diagonal)
    for i in range(nx):
        for j in range(ny):
            for q in range(4):
                a, b = i + di[q], j + dj[q]
                if 0 <= a < nx and 0 <= b < ny and dist[a, b] + pen[q] < dist[i, j]:
                    dist[i, j] = dist[a, b] + pen[q]
                    planes[i, j, :] = planes[a, b, :]
    for i in range(nx - 1, -1, -1):
        for j in range(ny - 1, -1, -1):
            for q in range(4):
                a, b = i - di[q], j - dj[q]
                if 0 <= a < nx and 0 <= b < ny and dist[a, b] + pen[q] < dist[i, j]:
                    dist[i, j] = dist[a, b] + pen[q]
                    planes[i, j, :] = planes[a, b, :]
    return True
