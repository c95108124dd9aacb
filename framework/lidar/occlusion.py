"""Lidar occlusion image and per-tile visibility (SPEC §1.6 "Lidar occlusion").

Why: PDFMHT's negative information (a visible tile without detections loses occupancy, a visible
track that is missed loses existence) is only right if "visible" means the sensor could actually
see an object there. The authors decide it from the lidar: a tile is visible when the laser beams
that would cross an object standing on it (0.2–2 m above the road) went at least as far as the
tile, or returned nothing at all (open sky / no obstacle). A car in front stops those beams short,
so the tiles behind it get low visibility.

Both the image and the beam model are indexed by laser ring (:func:`framework.lidar.points.laser_rings`),
which is why this is KITTI-specific (SPEC §1.6).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from framework.geometry.grid import GridSpec, cached_check_tiles
from framework.lidar.ground import fit_ground
from framework.lidar.points import laser_rings, velodyne_to_bev
from framework.types import Calibration

FloatArray = NDArray[np.float64]

#: Rings used by the occlusion model (0..54: the lowest lasers mostly hit the road near the car).
N_OCCLUSION_RINGS = 55
#: Azimuth bins: [AZIMUTH_START, AZIMUTH_START + N_BINS·AZIMUTH_STEP) = [−1, 1) rad.
N_BINS = 200
AZIMUTH_START = -1.0
AZIMUTH_STEP = 0.01
#: Elevation steps [deg] of the beam model's table (:func:`beam_model`): the authors' rounded 1/3 and 1/2.
UPPER_STEP_DEG = 0.33333
LOWER_STEP_DEG = 0.5
#: Empirical correction of the beam slope (SPEC §1.6 "Beam model").
SLOPE_CORRECTION = 0.02
#: Beams are relevant when they pass CLEARANCE_LOW..CLEARANCE_HIGH above the ground: c_r ∈ [−2, −0.2).
CLEARANCE_LOW = -2.0
CLEARANCE_HIGH = -0.2
#: Visibility of a tile whose pixels are all empty ("unclear").
EMPTY_VISIBILITY = 0.3
#: visibility = min(1, (1 − VIS_FLOOR) / VIS_PIXELS · visible + VIS_FLOOR) (the authors' order of operations).
VIS_FLOOR = 0.05
VIS_PIXELS = 40.0
#: A pixel sees past the tile when its range exceeds distance − RANGE_MARGIN [m].
RANGE_MARGIN = 3.0


def beam_model() -> tuple[FloatArray, FloatArray]:
    """``(slopes, intercepts)``, each ``(55,)``: beam height = intercept + slope · BEV distance.

    Slope tan(elevation) − 0.02 and intercept 0.209 − 0.00036·r for r < 32, 0.126 − 0.00032·(r − 32)
    for r ≥ 32 (SPEC §1.6), in the BEV frame (z up from the camera; the v2 frame, ground near −1.65).

    The elevations are the authors' occlusion table (v2 ``occlusion.py``), not the nominal
    :func:`framework.lidar.points.ring_elevations`: 3 − 0.33333·r degrees in the upper block, and
    in the lower block 0.5° steps continuing from ring 31, e_r = e_31 − 0.5·(r − 31), so ring 32
    is at −7.83323° where the nominal table has −7.83°. Why: as the authors' code does, to be
    faithful to it. The ring window of a tile (beams 0.2–2 m above its corner) is a threshold
    on these heights, and with the nominal table the lower-block beams sit up to 3 mm lower at
    55 m, enough to move a ring in or out of a window now and then (measured on the scene-0
    sweeps: about 1 check tile in 10 000, by up to 0.12 in visibility).
    """
    r = np.arange(N_OCCLUSION_RINGS, dtype=np.float64)
    upper = 3.0 - UPPER_STEP_DEG * r
    degrees = np.where(r < 32, upper, upper[31] - LOWER_STEP_DEG * (r - 31.0))
    slopes = np.tan(degrees * np.pi / 180.0) - SLOPE_CORRECTION
    intercepts = np.where(r < 32, 0.209 - 0.00036 * r, 0.126 - 0.00032 * (r - 32.0))
    return slopes, intercepts


def occlusion_image(points_bev: ArrayLike, rings: ArrayLike) -> FloatArray:
    """``(55, 200)`` max BEV range [m] per (ring, azimuth bin); 0 where no point fell (SPEC §1.6).

    Azimuth = atan2(y, x) in the BEV frame, bins of 0.01 rad over [−1, 1); range = hypot(x, y).
    Points of rings ≥ 55 or outside the azimuth window are ignored.
    """
    pts, rr = _check_points(points_bev, rings)
    image = np.zeros((N_OCCLUSION_RINGS, N_BINS))
    _image_kernel(pts, rr, image)
    return image


def lidar_tile_visibility(
    points_bev: ArrayLike, rings: ArrayLike, planes: ArrayLike, spec: GridSpec, check: ArrayLike | None = None
) -> FloatArray:
    """``(nx, ny)`` lidar visibility of every check tile, 0 elsewhere (SPEC §1.6 "Per check tile").

    Per check tile (i, j), following the authors' code:

    * corner x_near = x0 + 3·i (the tile's near x edge), y_left = y0 + 3·j (its lower-y edge; the
      code calls it "left"); distance = hypot(x_near, y_left);
    * h = ground elevation at that corner from the tile's own plane, d − a·x − b·y (undivided,
      as :func:`framework.lidar.ground.ground_height` and the authors' code; reverting to
      (d − a·x − b·y) / c alone gives a mean |Δ| of 7e−5 against theirs on scene 0);
    * ring r is relevant when c_r = h − intercept_r − slope_r·distance ∈ [−2, −0.2), i.e. the
      beam passes 0.2–2 m above the ground there (:func:`beam_model`);
    * azimuth bins: from atan2(y_left, x_near + 3) to atan2(y_left + 3, x_near + 3), the span of
      the tile's **far** x edge, for every tile. **Quirk kept:** the authors' code has a
      left/right branch meant to pick other corners on one side of the grid, but its condition
      (``tiley*3 < gridstart_y``) is never true, so what actually runs, and what we implement, is
      this far-edge span on both sides. The bins taken are those holding either end bearing and
      all between: start ⌊(θ_lo + 1)/0.01⌋ clipped to [0, 199], end (exclusive)
      ⌊(θ_hi + 1)/0.01⌋ + 1 clipped to [1, 200]. Decision: as the authors' code does (v2
      ``occlusionImg2Grid``), to be faithful to it; it is also the natural reading, since the
      bin holding θ_hi covers part of the tile. Measured on the real scene-0 sweeps: our former
      half-open slice, which dropped that end bin, alone leaves a mean |Δ| of 0.017 against theirs
      (the largest single item of D10);
    * if no pixel is selected or all selected pixels are empty → 0.3 ("unclear");
    * otherwise visible = #(pixels with range > distance − 3 m) + #(empty pixels) and
      visibility = min(1, 0.05 + 0.95·visible/40).

    With :func:`framework.lidar.ground.fit_ground` and :func:`framework.lidar.points.laser_rings`
    this reproduces the authors' tile visibility on the real scene-0 sweeps exactly when their
    rings are split on the same (velodyne) y, and to a mean |Δ| of 2e−5 (max 0.024) when split on
    the camera-frame y, as their code does (docs/pdfmht_vs_authors.md D10; before: 0.031).

    Tiles outside the check set get 0 (SPEC §1.6, through the detection mask).

    Parameters
    ----------
    points_bev
        ``(M, ≥3)`` BEV points (ground near z = −1.65).
    rings
        ``(M,)`` ring of every point (:func:`framework.lidar.points.laser_rings`).
    planes
        ``(nx, ny, 4)`` ground planes (:func:`framework.lidar.ground.fit_ground`).
    spec
        Tile grid.
    check
        ``(nx, ny)`` bool check-tile mask; default
        :func:`framework.geometry.grid.cached_check_tiles`.
    """
    planes = np.ascontiguousarray(planes, dtype=np.float64)
    if planes.shape != (*spec.shape, 4):
        raise ValueError(f"ground planes must have shape {(*spec.shape, 4)}, got {planes.shape}")
    image = occlusion_image(points_bev, rings)
    if check is None:
        check = cached_check_tiles(spec)
    check = np.asarray(check, dtype=bool)
    if check.shape != spec.shape:
        raise ValueError(f"check mask must have shape {spec.shape}, got {check.shape}")
    ti, tj = np.nonzero(check)
    slopes, intercepts = beam_model()
    out = np.zeros(spec.shape)
    settings = np.array([spec.x0, spec.y0, spec.tile])
    _tile_kernel(image, ti.astype(np.int64), tj.astype(np.int64), planes, slopes, intercepts, settings, out)
    return out


def lidar_visibility(
    spec: GridSpec, points: ArrayLike, calibration: Calibration
) -> tuple[FloatArray, FloatArray]:
    """Lidar tile visibility and ground planes of one KITTI sweep (SPEC §1.6, §1.8 step 1).

    What PDFMHT's ``tracker.visibility=lidar`` uses each frame. It is here, not in the tracker,
    because it depends only on the sweep, the calibration and the tile grid, and the lidar check
    (:mod:`framework.lidar.tracking_stats`) measures exactly this on real and simulated sweeps;
    framework code never imports a plugin (``tests/framework/test_layering.py``).

    Chains :func:`framework.lidar.points.velodyne_to_bev` and
    :func:`~framework.lidar.points.laser_rings` (ring order comes from the raw file order),
    :func:`framework.lidar.ground.fit_ground` and
    :func:`lidar_tile_visibility`. The planes are returned too because
    the tracker needs them anyway (SPEC §1.11: heights above ground, evaluation projection), and
    fitting them twice would double the cost.

    Parameters
    ----------
    spec
        Tile grid.
    points
        ``(M, 4)`` float32 velodyne points in file order (:func:`framework.kitti.lidar.read_velodyne`).
    calibration
        The sequence's calibration (velodyne → rectified camera).

    Returns
    -------
    tile_visibility
        ``(nx, ny)`` visibility in [0.05, 1] on check tiles (0.3 where the lidar saw nothing
        relevant), 0 elsewhere.
    planes
        ``(nx, ny, 4)`` ground planes (a, b, c, d), height above ground = a·x + b·y + c·z − d.
    """
    raw = np.asarray(points)
    if raw.ndim != 2 or raw.shape[1] < 3:
        raise ValueError(f"lidar_visibility expects (M, 4) velodyne points, got shape {raw.shape}")
    bev = velodyne_to_bev(raw, calibration)
    rings = laser_rings(raw)
    planes = fit_ground(bev, spec)
    return lidar_tile_visibility(bev, rings, planes, spec), planes


def _check_points(points_bev: ArrayLike, rings: ArrayLike) -> tuple[NDArray, NDArray]:
    pts = np.asarray(points_bev, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] < 2:
        raise ValueError(f"expected (M, 3) BEV points, got shape {pts.shape}")
    rr = np.ascontiguousarray(rings, dtype=np.int64).reshape(-1)
    if len(rr) != len(pts):
        raise ValueError(f"{len(pts)} points but {len(rr)} ring indices")
    return np.ascontiguousarray(pts), rr


@njit(cache=True, error_model="numpy")
def _image_kernel(pts: NDArray, rings: NDArray, image: NDArray) -> None:
    """Max BEV range per (ring, azimuth bin) into ``image``."""
    n_rings, n_bins = image.shape
    for k in range(pts.shape[0]):
        r = rings[k]
        if r < 0 or r >= n_rings:
            continue
        x, y = pts[k, 0], pts[k, 1]
        if x <= 0.0 or abs(y) > 1.5575 * x:  # cheap reject: |azimuth| > 1 rad (tan 1 = 1.55741)
            continue
        b = int(math.floor((math.atan2(y, x) - AZIMUTH_START) / AZIMUTH_STEP))
        if b < 0 or b >= n_bins:
            continue
        rng = math.hypot(x, y)
        if rng > image[r, b]:
            image[r, b] = rng


@njit(cache=True, error_model="numpy")
def _tile_kernel(image: NDArray, ti: NDArray, tj: NDArray, planes: NDArray, slopes: NDArray, intercepts: NDArray,
                 settings: NDArray, out: NDArray) -> None:
    """Visibility of every check tile (ti[t], tj[t]) into ``out`` (see :func:`lidar_tile_visibility`)."""
    x0, y0, tile = settings[0], settings[1], settings[2]
    n_rings, n_bins = image.shape
    per_pixel = (1.0 - VIS_FLOOR) / VIS_PIXELS
    for t in range(ti.shape[0]):
        i, j = ti[t], tj[t]
        x_near = x0 + tile * i
        y_left = y0 + tile * j
        distance = math.hypot(x_near, y_left)
        a, b, d = planes[i, j, 0], planes[i, j, 1], planes[i, j, 3]
        h = d - a * x_near - b * y_left  # undivided, as framework.lidar.ground.ground_height
        lo = int(math.floor((math.atan2(y_left, x_near + tile) - AZIMUTH_START) / AZIMUTH_STEP))
        hi = int(math.floor((math.atan2(y_left + tile, x_near + tile) - AZIMUTH_START) / AZIMUTH_STEP)) + 1
        lo = min(max(lo, 0), n_bins - 1)
        hi = min(max(hi, 1), n_bins)
        n_pixels = 0
        n_empty = 0
        n_far = 0
        for r in range(n_rings):
            clearance = h - intercepts[r] - slopes[r] * distance
            if clearance < CLEARANCE_LOW or clearance >= CLEARANCE_HIGH:
                continue
            for q in range(lo, hi):
                n_pixels += 1
                value = image[r, q]
                if value == 0.0:
                    n_empty += 1
                elif value > distance - RANGE_MARGIN:
                    n_far += 1
        if n_empty == n_pixels:
            out[i, j] = EMPTY_VISIBILITY
        else:
            out[i, j] = min(1.0, per_pixel * (n_far + n_empty) + VIS_FLOOR)
