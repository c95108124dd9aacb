"""Training samples for VoxelJones: anchor-frame voxel grids and their box features (SPEC §4.1, §4.4).

Why a separate voxeliser from the inference one (:mod:`.voxels`): inference fills one 72 × 72 grid
per tile and base angle and slides anchors over it, while training needs the grid of *one* anchor
at an arbitrary continuous position and heading (a perturbed car, a random negative). Both use the
same rule, so a training sample is exactly what the cascade would see for an anchor at that pose:

* points are in the project's BEV frame; each point's height above ground comes from the plane
  of its own 3 m tile (:func:`framework.lidar.ground.fit_ground`); points outside the tile grid
  are dropped, as in inference;
* in the anchor frame (u forward along the heading, v left) the voxel is
  ``(floor(8·u) + 24, floor(8·v) + 16, floor(8·height) − 1)`` and is kept inside 48 × 32 × 20.

A sample is stored as a ``(48, 32)`` int32 array of 20-bit column masks (bit k = layer k
occupied): 6 kB instead of 30 kB for a boolean grid, and the integral volume is built from it in
one pass. A feature is "box [u_lo, u_hi) × [v_lo, v_hi) × [z_lo, z_hi) holds an occupied voxel",
evaluated in O(1) per box by 8-corner inclusion–exclusion on the ``(49, 33, 21)`` integral volume.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange
from numpy.typing import ArrayLike, NDArray

from framework.api import CAR, VAN, Calibration, GroundTruth
from framework.geometry.grid import GridSpec
from framework.lidar.ground import fit_ground
from framework.lidar.points import velodyne_to_bev

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Anchor grid in voxels: u (forward, 6 m), v (left, 4 m), z (height 0.125–2.625 m).
N_U, N_V, N_Z = 48, 32, 20
#: Voxels per metre and the voxel index of the anchor centre.
VOXELS_PER_M = 8.0
CENTRE_U, CENTRE_V = 24, 16
#: Radius [m] around an anchor centre that holds every point of its box (half-diagonal of 6 × 4 m).
ANCHOR_REACH = math.hypot(3.0, 2.0) + 1e-6
#: Heights [m] kept per frame: the anchor band [0.125, 2.625) widened by the largest z perturbation.
HEIGHT_MARGIN = 0.35
#: The VoxelJones ground grid (SPEC §4.1: grndstart (−1, −16) tiles, grndlen (20, 32), 3 m tiles).
GROUND_GRID = GridSpec(tile=3.0, x0=-3.0, y0=-48.0, nx=20, ny=32)
#: Labelled cars used as positives: KITTI "hard" scored and inside the detector's view (SPEC §4.4).
MAX_TRUNCATION, MAX_OCCLUSION, MIN_BOX_HEIGHT = 0.5, 2, 25.0
VIEW_X, VIEW_Y = (4.0, 50.0), 40.0
#: Negatives: centre distance to any Car/Van above this [m], inside 0.866·x − 1.3 > |y| (SPEC §4.4).
AVOID_DISTANCE = 1.75
VIEW_SLOPE, VIEW_OFFSET = 0.866, 1.3
#: Positive perturbations (SPEC §4.4): coarse = half the 0.5 m / π/8 coarse cell (+10 %), with
#: ±0.055 m in height; fine = half the 0.125 m / π/16 fine cell.
COARSE_SHIFT, COARSE_ANGLE, Z_SHIFT = 0.275, 1.1 * math.pi / 16, 0.055
FINE_SHIFT, FINE_ANGLE = 0.0625, math.pi / 32


@dataclass(frozen=True)
class FramePoints:
    """One sweep's points in the height band, bucketed by ground tile (what anchors are cut from).

    Attributes
    ----------
    xs, ys, hs
        ``(n,)`` float64 BEV x, y [m] and height above the local ground [m], grouped by tile.
    start
        ``(nx·ny + 1,)`` int64: the points of tile (i, j) are ``start[i·ny + j] : start[i·ny + j + 1]``.
    spec
        The tile grid.
    """

    xs: FloatArray
    ys: FloatArray
    hs: FloatArray
    start: IntArray
    spec: GridSpec


@dataclass(frozen=True)
class FrameLabels:
    """The labels of one frame that training needs.

    Attributes
    ----------
    cars
        ``(n, 3)`` x, y, heading of the positives (scored Cars inside the view).
    avoid
        ``(m, 2)`` x, y centres of every Car and Van (negatives keep away from them).
    """

    cars: FloatArray
    avoid: FloatArray


def prepare_frame(points_velo: ArrayLike, calibration: Calibration, spec: GridSpec = GROUND_GRID) -> FramePoints:
    """BEV points, ground planes and per-point heights of one velodyne sweep.

    Parameters
    ----------
    points_velo
        ``(M, 4)`` (or ``(M, 3)``) velodyne points.
    calibration
        The sequence's calibration (velodyne → BEV).
    spec
        Ground tile grid (the VoxelJones one by default).

    Raises
    ------
    ValueError
        Points of the wrong shape or with NaN/inf coordinates.
    """
    pts = np.asarray(points_velo)
    if pts.ndim != 2 or pts.shape[1] < 3:
        raise ValueError(f"training sweep must have shape (M, 4) or (M, 3), got {pts.shape}")
    if not np.isfinite(pts[:, :3]).all():
        raise ValueError("training sweep contains NaN or infinite coordinates")
    bev = velodyne_to_bev(pts, calibration)
    planes = fit_ground(bev, spec)
    return points_from_bev(bev, planes, spec)


def points_from_bev(bev: ArrayLike, planes: ArrayLike, spec: GridSpec = GROUND_GRID) -> FramePoints:
    """Heights above each point's tile plane, band-limited and bucketed by tile (see :class:`FramePoints`)."""
    bev = np.ascontiguousarray(bev, dtype=np.float64)
    planes = np.ascontiguousarray(planes, dtype=np.float64)
    if bev.ndim != 2 or bev.shape[1] < 3:
        raise ValueError(f"BEV points must have shape (M, 3), got {bev.shape}")
    if planes.shape != (*spec.shape, 4):
        raise ValueError(f"ground planes must have shape {(*spec.shape, 4)}, got {planes.shape}")
    ti = np.floor((bev[:, 0] - spec.x0) / spec.tile).astype(np.int64)
    tj = np.floor((bev[:, 1] - spec.y0) / spec.tile).astype(np.int64)
    inside = (ti >= 0) & (ti < spec.nx) & (tj >= 0) & (tj < spec.ny)
    bev, ti, tj = bev[inside], ti[inside], tj[inside]
    p = planes[ti, tj]
    h = p[:, 0] * bev[:, 0] + p[:, 1] * bev[:, 1] + p[:, 2] * bev[:, 2] - p[:, 3]
    keep = (h >= 1.0 / VOXELS_PER_M - HEIGHT_MARGIN) & (h < (N_Z + 1) / VOXELS_PER_M + HEIGHT_MARGIN)
    tile = ti[keep] * spec.ny + tj[keep]
    order = np.argsort(tile, kind="stable")
    start = np.searchsorted(tile[order], np.arange(spec.nx * spec.ny + 1)).astype(np.int64)
    return FramePoints(np.ascontiguousarray(bev[keep][order, 0]), np.ascontiguousarray(bev[keep][order, 1]),
                       np.ascontiguousarray(h[keep][order]), start, spec)


def frame_labels(gt: GroundTruth) -> FrameLabels:
    """Positives and avoid boxes of one frame (SPEC §4.4 ``getPositives.py``).

    Positives are Cars that KITTI scores at the "hard" level (truncation ≤ 0.5, occlusion ≤ 2,
    image box ≥ 25 px high) with 4 < x < 50 m and |y| < 40 m. Every Car and Van, scored or not,
    is an avoid box: an unscored car is still a car, and a Van is the neighbouring class KITTI
    does not count as a false positive.
    """
    bev = gt.boxes.bev
    height = gt.bbox2d[:, 3] - gt.bbox2d[:, 1]
    car = gt.category == CAR
    scored = car & (gt.truncated <= MAX_TRUNCATION) & (gt.occluded <= MAX_OCCLUSION) & (height >= MIN_BOX_HEIGHT)
    view = (bev[:, 0] > VIEW_X[0]) & (bev[:, 0] < VIEW_X[1]) & (np.abs(bev[:, 1]) < VIEW_Y)
    avoid = car | (gt.category == VAN)
    return FrameLabels(np.ascontiguousarray(bev[scored & view, :3]), np.ascontiguousarray(bev[avoid, :2]))


# ---------------------------------------------------------------------------------------------------
# Anchors
# ---------------------------------------------------------------------------------------------------

def perturbed_anchors(cars: FloatArray, copies: int, shift: float, angle: float, z_shift: float,
                      rng: np.random.Generator) -> FloatArray:
    """``(n·copies, 4)`` anchors (x, y, heading, dz) around each car, uniform in ±shift, ±angle, ±z_shift.

    Why perturb: at inference the nearest anchor is up to half a cell away from a car in position
    and heading, so the trees must accept the car anywhere inside that cell (SPEC §4.4 step 2).
    The shift is drawn in the car's own frame (it is the same uniform square in any frame up to a
    rotation; the car frame makes "±0.275 m along the car" explicit).
    """
    cars = np.asarray(cars, dtype=np.float64).reshape(-1, 3)
    n = len(cars) * copies
    base = np.repeat(cars, copies, axis=0)
    du = rng.uniform(-shift, shift, n)
    dv = rng.uniform(-shift, shift, n)
    c, s = np.cos(base[:, 2]), np.sin(base[:, 2])
    out = np.empty((n, 4))
    out[:, 0] = base[:, 0] + c * du - s * dv
    out[:, 1] = base[:, 1] + s * du + c * dv
    out[:, 2] = base[:, 2] + rng.uniform(-angle, angle, n)
    out[:, 3] = rng.uniform(-z_shift, z_shift, n)
    return out


def random_anchors(n: int, avoid: FloatArray, rng: np.random.Generator) -> FloatArray:
    """``(≤ n, 4)`` background anchors: uniform in the view, any heading, > 1.75 m from every Car/Van.

    The view is 4 < x < 50, |y| < min(40, 0.866·x − 1.3) (the detector's check area). Headings
    are continuous in [0, 2π): the cascade is run at every π/16 heading and 0.125 m position, and
    continuous draws cover the quantisation phase of both. Rejected draws are not replaced, so a
    crowded frame gives slightly fewer anchors (the count is what the statistics report).
    """
    x = rng.uniform(VIEW_X[0], VIEW_X[1], n)
    ymax = np.minimum(VIEW_Y, VIEW_SLOPE * x - VIEW_OFFSET)
    y = rng.uniform(-1.0, 1.0, n) * np.maximum(ymax, 0.0)
    keep = ymax > 0
    avoid = np.asarray(avoid, dtype=np.float64).reshape(-1, 2)
    if len(avoid):
        d2 = (x[:, None] - avoid[None, :, 0]) ** 2 + (y[:, None] - avoid[None, :, 1]) ** 2
        keep &= d2.min(axis=1) > AVOID_DISTANCE**2
    out = np.column_stack([x, y, rng.uniform(0.0, 2 * np.pi, n), np.zeros(n)])
    return out[keep]


# ---------------------------------------------------------------------------------------------------
# Voxelisation and features (numba)
# ---------------------------------------------------------------------------------------------------

def voxelise(frame: FramePoints, anchors: ArrayLike) -> NDArray[np.int32]:
    """``(A, 48, 32)`` int32 column masks of the anchor grids of ``anchors (A, 4)`` = (x, y, heading, dz).

    ``dz`` is added to every height before quantising (the vertical perturbation of a positive).
    """
    anchors = np.ascontiguousarray(anchors, dtype=np.float64).reshape(-1, 4)
    if not np.isfinite(anchors).all():
        raise ValueError("anchors contain NaN or infinity")
    out = np.zeros((len(anchors), N_U, N_V), dtype=np.int32)
    spec = frame.spec
    _voxelise_kernel(frame.xs, frame.ys, frame.hs, frame.start, spec.nx, spec.ny, spec.x0, spec.y0, spec.tile,
                     anchors, out)
    return out


@njit(cache=True, parallel=True)
def _voxelise_kernel(xs: NDArray, ys: NDArray, hs: NDArray, start: NDArray, nx: int, ny: int, x0: float, y0: float,
                     tile: float, anchors: NDArray, out: NDArray) -> None:
    """Fill ``out[a]`` with the voxel columns of anchor ``a`` (only tiles within reach are visited)."""
    reach2 = ANCHOR_REACH * ANCHOR_REACH
    for a in prange(anchors.shape[0]):
        ax, ay, th, dz = anchors[a, 0], anchors[a, 1], anchors[a, 2], anchors[a, 3]
        c, s = math.cos(th), math.sin(th)
        i_lo = max(int(math.floor((ax - ANCHOR_REACH - x0) / tile)), 0)
        i_hi = min(int(math.floor((ax + ANCHOR_REACH - x0) / tile)), nx - 1)
        j_lo = max(int(math.floor((ay - ANCHOR_REACH - y0) / tile)), 0)
        j_hi = min(int(math.floor((ay + ANCHOR_REACH - y0) / tile)), ny - 1)
        for i in range(i_lo, i_hi + 1):
            for j in range(j_lo, j_hi + 1):
                t = i * ny + j
                for p in range(start[t], start[t + 1]):
                    dx = xs[p] - ax
                    dy = ys[p] - ay
                    if dx * dx + dy * dy > reach2:
                        continue
                    iu = math.floor(VOXELS_PER_M * (c * dx + s * dy)) + CENTRE_U
                    iv = math.floor(VOXELS_PER_M * (c * dy - s * dx)) + CENTRE_V
                    if iu < 0 or iu >= N_U or iv < 0 or iv >= N_V:
                        continue
                    k = math.floor(VOXELS_PER_M * (hs[p] + dz)) - 1
                    if k < 0 or k >= N_Z:
                        continue
                    out[a, int(iu), int(iv)] |= np.int32(1) << np.int32(k)


def columns_to_occupancy(columns: ArrayLike) -> NDArray[np.bool_]:
    """``(..., 48, 32, 20)`` bool occupancy from ``(..., 48, 32)`` column masks."""
    cols = np.asarray(columns, dtype=np.int32)
    return ((cols[..., None] >> np.arange(N_Z, dtype=np.int32)) & 1).astype(bool)


def occupancy_to_columns(occupancy: ArrayLike) -> NDArray[np.int32]:
    """``(..., 48, 32)`` int32 column masks from ``(..., 48, 32, 20)`` bool occupancy."""
    occ = np.asarray(occupancy, dtype=bool)
    if occ.shape[-3:] != (N_U, N_V, N_Z):
        raise ValueError(f"occupancy must end in shape ({N_U}, {N_V}, {N_Z}), got {occ.shape}")
    return (occ.astype(np.int32) << np.arange(N_Z, dtype=np.int32)).sum(axis=-1).astype(np.int32)


def random_boxes(n: int, rng: np.random.Generator, min_volume: int = 8) -> IntArray:
    """``(n, 6)`` int64 distinct random boxes (u_lo, v_lo, z_lo, u_hi, v_hi, z_hi) of ≥ ``min_volume`` voxels.

    Why this distribution: the useful VoxelJones boxes range from thin slabs (a roof line, a side
    wall) to most of the anchor (BT630's volumes are 8..5616 voxels). Each side length is drawn
    log-uniformly in [1, axis length] so thin and wide boxes are equally represented, then the
    start uniformly among the positions where the box fits.
    """
    limits = np.array([N_U, N_V, N_Z])
    found: dict[tuple[int, ...], None] = {}
    while len(found) < n:
        m = 2 * (n - len(found)) + 16
        length = np.floor(np.exp(rng.uniform(0.0, np.log(limits + 1.0), (m, 3)))).astype(np.int64)
        length = np.clip(length, 1, limits)
        lo = np.floor(rng.random((m, 3)) * (limits - length + 1)).astype(np.int64)
        boxes = np.hstack([lo, lo + length])
        for row in boxes[length.prod(axis=1) >= min_volume]:
            found.setdefault(tuple(int(v) for v in row))
            if len(found) == n:
                break
    return np.array(list(found), dtype=np.int64).reshape(n, 6)


def box_features(columns: NDArray[np.int32], boxes: IntArray) -> NDArray[np.uint8]:
    """``(A, F)`` uint8: 1 where box f of ``boxes (F, 6)`` holds an occupied voxel of sample a.

    Each sample's integral volume is built once (O(48·32·20)), then every box costs 8 lookups.
    """
    columns = np.ascontiguousarray(columns, dtype=np.int32)
    boxes = np.ascontiguousarray(boxes, dtype=np.int64)
    if columns.ndim != 3 or columns.shape[1:] != (N_U, N_V):
        raise ValueError(f"voxel columns must have shape (A, {N_U}, {N_V}), got {columns.shape}")
    check_boxes(boxes)
    out = np.empty((len(columns), len(boxes)), dtype=np.uint8)
    _features_kernel(columns, boxes, out)
    return out


def check_boxes(boxes: NDArray) -> None:
    """Raise :class:`ValueError` unless ``boxes`` is ``(F, 6)`` with 0 ≤ lo ≤ hi ≤ (48, 32, 20)."""
    if boxes.ndim != 2 or boxes.shape[1] != 6:
        raise ValueError(f"boxes must have shape (F, 6), got {boxes.shape}")
    lo, hi = boxes[:, :3], boxes[:, 3:]
    if (lo < 0).any() or (hi > np.array([N_U, N_V, N_Z])).any() or (lo > hi).any():
        raise ValueError(f"boxes must satisfy 0 <= lo <= hi <= ({N_U}, {N_V}, {N_Z})")


@njit(cache=True)
def integral_volume(columns: NDArray, out: NDArray) -> None:
    """``out (49, 33, 21)`` int32: occupied voxels of ``columns (48, 32)`` with indices below (i, j, k)."""
    out[0, :, :] = 0
    out[:, 0, :] = 0
    out[:, :, 0] = 0
    for i in range(N_U):
        for j in range(N_V):
            col = columns[i, j]
            run = 0
            for k in range(N_Z):
                run += (col >> k) & 1
                # out[i+1, j+1, k+1] = column prefix + the (i, j) inclusion–exclusion of the slices below
                out[i + 1, j + 1, k + 1] = run + out[i, j + 1, k + 1] + out[i + 1, j, k + 1] - out[i, j, k + 1]


@njit(cache=True)
def box_count(g: NDArray, u0: int, v0: int, z0: int, u1: int, v1: int, z1: int) -> int:
    """Occupied voxels in [u0, u1) × [v0, v1) × [z0, z1) from the integral volume ``g``."""
    return (g[u1, v1, z1] - g[u0, v1, z1] - g[u1, v0, z1] - g[u1, v1, z0]
            + g[u0, v0, z1] + g[u0, v1, z0] + g[u1, v0, z0] - g[u0, v0, z0])


@njit(cache=True, parallel=True)
def _features_kernel(columns: NDArray, boxes: NDArray, out: NDArray) -> None:
    n = columns.shape[0]
    n_chunks = min(n, 64)
    for c in prange(n_chunks):
        g = np.empty((N_U + 1, N_V + 1, N_Z + 1), dtype=np.int32)
        for a in range(c * n // n_chunks, (c + 1) * n // n_chunks):
            integral_volume(columns[a], g)
            for f in range(boxes.shape[0]):
                b = boxes[f]
                out[a, f] = 1 if box_count(g, b[0], b[1], b[2], b[3], b[4], b[5]) > 0 else 0
