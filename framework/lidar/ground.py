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
d − a·x − b·y, **without** dividing by c. Decision: the exact elevation of the plane is
(d − a·x − b·y) / c, but the authors' code (v2 ``occlusion.py`` at the tile corners,
``ground.py`` ``planes2Transforms`` at the tile centres) and SPEC §1.6 use the undivided form;
c ≥ 0.99 for accepted planes, so the two differ by under 1 % of d − a·x − b·y (≤ 2 cm at road
level). We take theirs, to be faithful to their code: with it and the other details of
:func:`fit_ground` and :func:`framework.lidar.occlusion.lidar_tile_visibility` matched to their
code, our tile visibility on the real scene-0 sweeps reproduces theirs (docs/pdfmht_vs_authors.md
D10), and their computation measured better there than ours had (MOTA w/o genuity 69.05 vs 66.19).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from framework.geometry.grid import GridSpec
from framework.lidar.plane_pca import pca_plane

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
#: Nominal height-histogram bin [m] of the initial plane: ⌊range / HIST_BIN⌋ + 1 equal bins over [min z, max z].
HIST_BIN = 0.3
#: Inlier band [m] (|height| < INLIER), also the "below the plane" threshold.
INLIER = 0.15
#: Planes evaluated per supertile: the initial level plane and up to N_PLANES − 1 PCA refits
#: (the authors' ``sac_niter = 8`` loop evaluates one plane per pass; the refit made in the last
#: pass is never scored).
N_PLANES = 8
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
    """``(N,)`` ground elevation d − a·x − b·y at BEV positions ``xy (N, 2)`` (undivided: module docstring).

    Each position uses the plane of its tile; positions outside the grid use the nearest edge
    tile (its plane extrapolated), because callers such as the occlusion model evaluate tile
    corners that lie on the grid's outer edge.
    """
    planes = np.asarray(planes, dtype=np.float64)
    if planes.shape != (*spec.shape, 4):
        raise ValueError(f"ground planes must have shape {(*spec.shape, 4)}, got {planes.shape}")
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    idx = spec.tile_of(xy)
    i = np.clip(idx[:, 0], 0, spec.nx - 1)
    j = np.clip(idx[:, 1], 0, spec.ny - 1)
    p = planes[i, j]
    return p[:, 3] - p[:, 0] * xy[:, 0] - p[:, 1] * xy[:, 1]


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
    4. Each tile takes the higher-scoring accepted supertile of the (up to) two covering it. On
       a tie it keeps the supertile in whose lower-y column it lies (layer 0 for even j, layer 1
       for odd j): the authors' code visits the two in that order and replaces only on a strictly
       higher score.
    5. Tiles without an accepted plane copy the plane of the nearest fitted tile by a two-pass
       chamfer distance transform, with the authors' neighbours and order: the forward pass (rows
       ascending) looks at (i, j−1) and (i−1, j) with penalty 1, then (i−1, j−1) with 1.5; the
       backward pass at (i, j+1), (i+1, j), (i+1, j+1); the first strictly nearer candidate wins.
       Three neighbours per pass (no anti-diagonal), so the distances are cruder than a full
       chamfer transform's, but this decides which fitted plane an empty tile copies, and an
       empty tile far from the points extrapolates that plane's tilt over tens of metres.

    Decisions (4, 5 and those of :func:`_fit_supertile`): as the authors' code does (v2
    ``ground.py``), to be faithful to it; measured on the real scene-0 sweeps, where our planes
    now equal theirs on the same points (to 4e−11) and our tile visibility theirs
    (docs/pdfmht_vs_authors.md D10; that computation scores MOTA 69.05 w/o genuity on scene 0
    against 66.19 for our former one). Reverting one item at a time, the mean |Δ| of ground
    height at the check-tile centres against theirs becomes: our former fill (four neighbours per
    pass, (i−1, j) first) 0.19 m, up to 6.9 m, and tile visibility 0.010; the former fill order
    alone 0.017 m; layer 0 on every tie about 1e−6 m (rare, up to 6 cm; visibility unchanged).

    Not adopted (plain bugs of their code): in the offset layer their supertile index folds the
    edge columns j = 0 and j = ny − 1 into the neighbouring row of supertiles, and their
    preselection keeps points on the grid's far edges, whose tile index then aliases into
    another supertile. If no tile is fitted at all their planes stay all zero; we use the level
    plane.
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
        raise ValueError(f"fit_ground expects (M, 3) BEV points, got shape {pts.shape}")
    pts = np.ascontiguousarray(pts[:, :3])
    settings = np.array([spec.x0, spec.y0, spec.tile, PRESELECT_SLOPE, PRESELECT_BASE + PRESELECT_OFFSET,
                         HIST_BIN, INLIER, MIN_NORMAL_Z, MAX_BELOW, EDGE_PENALTY, DIAGONAL_PENALTY])
    planes = np.zeros((spec.nx, spec.ny, 4))
    any_fit = _fit_ground_kernel(pts, spec.nx, spec.ny, settings, MIN_POINTS, MIN_INLIERS, N_PLANES, planes)
    if not any_fit:
        return flat_ground(spec)
    return planes


@njit(cache=True, error_model="numpy")
def _initial_height(sub: NDArray, nominal_bin: float, half_band: float) -> float:
    """Elevation of the initial level plane of one supertile's points ``sub (n, 3)``, n ≥ 1.

    The lowest well-populated height layer: the points' z range [min z, max z] is cut into
    k = ⌊range / nominal_bin⌋ + 1 **equal** bins of width range / k (so the bins span the range
    exactly and are at most ``nominal_bin`` wide), and the plane goes through the centre of the
    lowest bin holding more than half as many points as the fullest one. With a single bin
    (range < ``nominal_bin``) it is min(max z, min z + ``half_band``).

    Why equal-width bins over the range rather than fixed 0.3 m bins from min z: that is what the
    authors' code does (v2 ``ground.py``, ``np.histogram(z, bins=k)``), to be faithful to it.
    The two put the bin centres, hence the initial plane, in different places, and with ties
    kept by the initial plane (:func:`_fit_supertile`) that plane is often the final one: on the
    scene-0 sweeps fixed bins alone raise the mean |Δ| against theirs to 0.10 m in ground height
    at the check-tile centres and 0.0055 in tile visibility. Their bin assignment is reproduced
    exactly: edges min z + i·(range / k), the last edge max z itself, each bin half-open except
    the last, which holds max z (numpy's rule).

    Why start low: the fullest layer may be a car or a wall; the road is the lowest layer with
    many points.
    """
    n = sub.shape[0]
    zmin = math.inf
    zmax = -math.inf
    for k in range(n):
        zmin = min(zmin, sub[k, 2])
        zmax = max(zmax, sub[k, 2])
    span = zmax - zmin
    n_bins = int(span / nominal_bin) + 1
    if n_bins == 1:
        return min(zmax, zmin + half_band)
    width = span / n_bins
    scale = n_bins / span
    counts = np.zeros(n_bins, dtype=np.int64)
    for k in range(n):
        z = sub[k, 2]
        # a multiplication, not a division (a third of the pass): the estimate only has to be
        # within one bin, because the edge test below settles every point exactly
        b = min(int((z - zmin) * scale), n_bins - 1)
        # the float estimate can be one off near an edge: settle it against the edges themselves
        if z < zmin + b * width:
            b -= 1
        elif b < n_bins - 1 and z >= zmin + (b + 1) * width:
            b += 1
        counts[b] += 1
    top = counts.max()
    first = 0
    for b in range(n_bins):
        if 2 * counts[b] > top:
            first = b
            break
    return (first + 0.5) * width + zmin


@njit(cache=True, error_model="numpy")
def _seen(scored: NDArray, n: int, a: float, b: float, c: float, d: float) -> bool:
    """True when the plane (a, b, c, d) equals one of the first ``n`` rows of ``scored``.

    Why the supertile fit may stop then: a pass is a pure function of the plane it scores (its
    inliers, their sums, the refit), so a plane met before starts the same passes over again;
    their inlier counts were all counted already, and the kept plane changes only on strictly
    more inliers. About half the refits on the real sweeps reproduce the plane just scored (the
    inliers did not change), so this saves about half the passes with bit-identical planes.
    """
    found = False  # a loop, not any(...): numba compiles no generator expressions
    for k in range(n):
        if scored[k, 0] == a and scored[k, 1] == b and scored[k, 2] == c and scored[k, 3] == d:
            found = True
            break
    return found


@njit(cache=True, error_model="numpy")
def _fit_supertile(sub: NDArray, settings: NDArray, min_inliers: int, n_planes: int, out: NDArray) -> float:
    """Fit one supertile's points ``sub (n, 3)``; write its plane into ``out (4,)``; return the score.

    Returns −1 when the fit is rejected. Steps (SPEC §1.6):

    1. Initial level plane at :func:`_initial_height`.
    2. Up to ``n_planes`` planes are scored, the initial one and then PCA refits: each refit takes
       the inliers (|height| < 0.15 m) of the plane just scored and fits them by PCA (normal =
       eigenvector of the smallest covariance eigenvalue, flipped up, through the inlier mean).
       The search stops early when a plane has no inliers, or when a refit is steeper than
       normal_z < 1/(1 + 0.1²) (that refit is discarded), or when a refit equals a plane already
       scored (the passes would only repeat, :func:`_seen`). The plane kept is the first one with
       the most inliers: a later plane replaces it only with **strictly more** inliers.
    3. Accept if fewer than 10 % of the points lie more than 0.15 m below it (a plane floating
       above the road, e.g. on car roofs, has many) and it has more than ``min_inliers``
       inliers. Score = inliers · (1 − below fraction).

    Decisions, as the authors' code does (v2 ``ground.py``: ``sac_niter = 8`` passes, each
    scoring one plane; ``npoints > best_npoints``), to be faithful to it (measured: see
    :func:`fit_ground`; reverting one item at a time on the scene-0 sweeps, the mean |Δ| of tile
    visibility against theirs becomes 0.007 for ties to the later plane, with 0.10 m mean ground
    difference, and 0.0002 for 9 planes):

    * 8 planes, not 9: the refit computed in the last pass is never scored;
    * ties keep the earlier plane, usually the level initial one. The cost: when the initial
      plane already holds every road point, the refit through their mean has no more inliers
      and the plane stays at the height-bin centre, up to 0.15 m off the road's mean height
      (inside the inlier band), and level on a gently sloped road. Our former rule (ties to the
      later refit) put it on the road; the authors' tracker ran with their rule.
    One deliberate difference: with 1 or 2 inliers the search stops, since the PCA normal of so
    few points is undefined (the authors' code refits anyway and takes whichever null vector
    LAPACK returns). It could matter only if such a refit happened to find the road again; on
    the scene-0 sweeps every plane equals theirs.
    """
    inlier, min_nz, max_below = settings[6], settings[7], settings[8]
    n = sub.shape[0]
    a, b_, c, d = 0.0, 0.0, 1.0, _initial_height(sub, settings[5], inlier)
    best = np.array([a, b_, c, d])
    best_in = 0
    best_below = 0
    cov = np.empty((3, 3))
    scored = np.empty((n_planes, 4))
    for it in range(n_planes):
        scored[it, 0], scored[it, 1], scored[it, 2], scored[it, 3] = a, b_, c, d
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
        if count > best_in:  # strictly more: ties keep the earlier plane (docstring)
            best_in = count
            best_below = below
            best[0], best[1], best[2], best[3] = a, b_, c, d
        if it == n_planes - 1 or count < 3:
            break
        ok, a, b_, c, d = pca_plane(count, sx, sy, sz, sxx, sxy, sxz, syy, syz, szz, min_nz, cov)
        if not ok or _seen(scored, it + 1, a, b_, c, d):
            break
    out[0], out[1], out[2], out[3] = best[0], best[1], best[2], best[3]
    ratio = best_below / n
    if ratio < max_below and best_in > min_inliers:
        return best_in * (1.0 - ratio)
    return -1.0


@njit(cache=True, error_model="numpy")
def _fit_layer(pts: NDArray, ti: NDArray, tj: NDArray, offset: int, nx: int, ny: int, settings: NDArray,
               min_points: int, min_inliers: int, n_planes: int, planes: NDArray, scores: NDArray) -> None:
    """Fit every supertile of one layer (tiles offset + 2S, offset + 2S + 1).

    A counting sort copies the points into supertile order (sweep order within a supertile), so
    each fit reads one contiguous slice: the same points in the same order as a per-supertile
    gather, with one pass fewer.
    """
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
    fill = counts[:-1].copy()
    ordered = np.empty((counts[sx * sy], 3))
    for k in range(n):
        s = key[k]
        if s >= 0 and counts[s + 1] - counts[s] >= min_points:
            q = fill[s]
            ordered[q, 0], ordered[q, 1], ordered[q, 2] = pts[k, 0], pts[k, 1], pts[k, 2]
            fill[s] = q + 1
    for s in range(sx * sy):
        lo, hi = counts[s], counts[s + 1]
        si = s // sy
        sj = s % sy
        scores[si, sj] = -1.0
        if hi - lo < min_points:
            continue
        scores[si, sj] = _fit_supertile(ordered[lo:hi], settings, min_inliers, n_planes, planes[si, sj])


@njit(cache=True, error_model="numpy")
def _fit_ground_kernel(pts: NDArray, nx: int, ny: int, settings: NDArray, min_points: int, min_inliers: int,
                       n_planes: int, planes: NDArray) -> bool:
    """Preselect, fit both layers, choose per tile and fill; write ``planes``; False if nothing fitted."""
    x0, y0, tile, slope, limit = settings[0], settings[1], settings[2], settings[3], settings[4]
    edge, diagonal = settings[9], settings[10]
    n = pts.shape[0]
    kept = np.empty((n, 3))
    kept_i = np.empty(n, dtype=np.int64)
    kept_j = np.empty(n, dtype=np.int64)
    m = 0
    for k in range(n):
        x, y, z = pts[k, 0], pts[k, 1], pts[k, 2]
        if z - slope * (abs(y) + x) >= limit:
            continue
        fi = math.floor((x - x0) / tile)
        fj = math.floor((y - y0) / tile)
        if fi >= 0 and fi < nx and fj >= 0 and fj < ny:
            kept[m, 0], kept[m, 1], kept[m, 2] = x, y, z
            kept_i[m] = int(fi)
            kept_j[m] = int(fj)
            m += 1
    sel, ti, tj = kept[:m], kept_i[:m], kept_j[:m]
    p0 = np.zeros((nx // 2, ny // 2, 4))
    s0 = np.full((nx // 2, ny // 2), -1.0)
    p1 = np.zeros(((nx - 1) // 2, (ny - 1) // 2, 4))
    s1 = np.full(((nx - 1) // 2, (ny - 1) // 2), -1.0)
    _fit_layer(sel, ti, tj, 0, nx, ny, settings, min_points, min_inliers, n_planes, p0, s0)
    _fit_layer(sel, ti, tj, 1, nx, ny, settings, min_points, min_inliers, n_planes, p1, s1)

    dist = np.full((nx, ny), math.inf)
    any_fit = False
    for i in range(nx):
        for j in range(ny):
            # the two covering supertiles; the one holding this tile in its lower-y column is
            # considered first and keeps ties (see fit_ground)
            s_a = -1.0
            s_b = -1.0
            if i // 2 < p0.shape[0] and j // 2 < p0.shape[1]:
                s_a = s0[i // 2, j // 2]
            u = (i - 1) // 2
            v = (j - 1) // 2
            if i >= 1 and j >= 1 and u < p1.shape[0] and v < p1.shape[1]:
                s_b = s1[u, v]
            first_is_layer0 = j % 2 == 0
            s_first, s_second = (s_a, s_b) if first_is_layer0 else (s_b, s_a)
            if s_first < 0 and s_second < 0:
                continue
            use_layer0 = first_is_layer0 if s_first >= s_second else not first_is_layer0
            if use_layer0:
                planes[i, j, :] = p0[i // 2, j // 2, :]
            else:
                planes[i, j, :] = p1[u, v, :]
            dist[i, j] = 0.0
            any_fit = True
    if not any_fit:
        return False
    # two-pass chamfer transform: each unfitted tile copies the plane of its nearest fitted tile.
    # Neighbours in the authors' order, first strictly nearer one wins: forward (i, j−1), (i−1, j)
    # at 1 and (i−1, j−1) at 1.5; backward the mirror image (see fit_ground).
    di = (0, -1, -1)
    dj = (-1, 0, -1)
    pen = (edge, edge, diagonal)
    for i in range(nx):
        for j in range(ny):
            for q in range(3):
                a, b = i + di[q], j + dj[q]
                if 0 <= a < nx and 0 <= b < ny and dist[a, b] + pen[q] < dist[i, j]:
                    dist[i, j] = dist[a, b] + pen[q]
                    planes[i, j, :] = planes[a, b, :]
    for i in range(nx - 1, -1, -1):
        for j in range(ny - 1, -1, -1):
            for q in range(3):
                a, b = i - di[q], j - dj[q]
                if 0 <= a < nx and 0 <= b < ny and dist[a, b] + pen[q] < dist[i, j]:
                    dist[i, j] = dist[a, b] + pen[q]
                    planes[i, j, :] = planes[a, b, :]
    return True
