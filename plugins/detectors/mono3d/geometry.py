"""2-D image box → BEV car measurement through the calibrated camera: two ranges, one bearing.

The box's horizontal centre gives the bearing, which is accurate. The range comes two ways:

* **ground** (:func:`boxes_to_bev`): a car stands on the road, and the lowest edge of its image box
  is where its nearest bottom edge touches the road. The camera ray through the bottom-edge centre
  of the box, intersected with the ground, gives the distance to the car's near face; the centre
  lies roughly half a car length farther along the line of sight (``centre_offset``, fitted on
  labelled scenes by :mod:`plugins.detectors.mono3d.calibrate`).
* **height** (:func:`height_bev`): a car is about as tall as any other car, so its distance along
  the optical axis is Z = f_y·H/(y2 − y1) with H an effective car height (the box spans the roof
  to the wheels' bottom plus perspective, so H and a centre offset are fitted, not taken as the
  labelled 1.5 m). It needs both horizontal box edges inside the image
  (:func:`truncation`), but no ground at all.

Why two: the ground range is exact on a flat road but fragile: on flat ground the image row v of
a ground point at depth z is v = c_v + f·h/z, so a row error δv becomes a depth error z²·δv/(f·h),
quadratic in range, and a 1° change of road slope or pitch (≈ 12 px) moves a ground intersection
at 40 m by tens of percent. On the evaluated scenes the roads mostly fall away (the six real
object frames: −26 % median range error), on the fitting scenes they mostly climb. The height range
has no horizon in it: its error is the spread of car heights and of the box's top and bottom
rows, a few percent, growing linearly with range. :func:`fuse_ranges` weights the two by their
fitted variances and falls back to the height range when they disagree beyond a gate. Range is
still the weak direction (the paper: MonoGRNet "distance estimation ... still inaccurate"), which
is why the noise model is radial (long along the line of sight, narrow across it).

Frames: the calibration's P2 projects rectified camera coordinates, which the project treats as
the BEV origin (SPEC "Conventions"); the camera-2 centre (6 cm to the side) is recovered from P2
so that rays start where the image was taken. BEV: x forward, y left, z up; flat ground z = −1.65.

Everything is vectorised over the boxes of a frame (no per-box Python loop).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from framework.api import RECT_TO_BEV
from framework.lidar.ground import CAMERA_HEIGHT

FloatArray = NDArray[np.float64]

#: Rays whose downward slope (−d_z / |d_xy|) is below this never meet the ground within ~1 km.
MIN_DOWNWARD_SLOPE = 1e-3
#: Fixed-point iterations of the ray / tile-plane intersection (tiles are 3 m; 4 is plenty).
PLANE_ITERATIONS = 4

#: :attr:`RangeFusion.source` codes: which range a measurement uses.
SOURCE_NONE, SOURCE_FUSED, SOURCE_GROUND, SOURCE_HEIGHT, SOURCE_DISAGREE = 0, 1, 2, 3, 4
#: Names of the source codes, for reports.
SOURCE_NAMES = ("none", "fused", "ground only", "height only", "height (disagreement)")


def camera_rays(P2: ArrayLike, u: ArrayLike, v: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """The camera-2 centre and the rays through pixels ``(u, v)``, both in the BEV frame.

    Returns
    -------
    origin : ``(3,)`` camera-2 centre [m] (BEV).
    directions : ``(N, 3)`` ray directions (BEV), scaled so that the rectified depth component is 1
        (i.e. BEV x component 1).
    """
    P2 = np.asarray(P2, dtype=np.float64).reshape(3, 4)
    M, p4 = P2[:, :3], P2[:, 3]
    centre_rect = -np.linalg.solve(M, p4)
    pix = np.stack([np.asarray(u, np.float64).ravel(), np.asarray(v, np.float64).ravel(),
                    np.ones(np.size(u))])
    d_rect = np.linalg.solve(M, pix).T  # (N, 3)
    d_rect = d_rect / d_rect[:, 2:3]
    rot = RECT_TO_BEV[:3, :3]
    return rot @ centre_rect, d_rect @ rot.T


def intersect_ground(origin: FloatArray, directions: FloatArray, planes: FloatArray | None = None,
                     spec: object | None = None, height: float = -CAMERA_HEIGHT) -> tuple[FloatArray, NDArray]:
    """Where each ray meets the ground.

    Parameters
    ----------
    origin, directions
        From :func:`camera_rays`.
    planes, spec
        Per-tile ground planes ``(nx, ny, 4)`` from :func:`framework.lidar.ground.fit_ground` and
        their :class:`~framework.geometry.grid.GridSpec`; ``None`` for flat ground.
    height
        Flat ground elevation [m] (BEV z), used without planes and as the starting point with them.

    Returns
    -------
    points : ``(N, 3)`` BEV ground points (NaN where invalid).
    valid : ``(N,)`` bool, False for rays that do not point down enough to meet the ground ahead.

    With planes, the intersection is a fixed-point iteration: intersect the flat ground, look up
    the plane of the tile hit, intersect that plane, repeat (:data:`PLANE_ITERATIONS` times).
    Known limit: a ray must point down to start, so a car whose road rises above the camera
    (bottom edge above the horizon: beyond 33 m on a 5 % climb) is dropped even with planes.
    """
    d = np.asarray(directions, np.float64).reshape(-1, 3)
    o = np.asarray(origin, np.float64).reshape(3)
    horizontal = np.hypot(d[:, 0], d[:, 1])
    valid = -d[:, 2] > MIN_DOWNWARD_SLOPE * horizontal
    dz = np.where(valid, d[:, 2], -1.0)
    lam = (height - o[2]) / dz
    if planes is not None and len(d):
        planes = np.asarray(planes, np.float64)
        for _ in range(PLANE_ITERATIONS):
            # The plane (a, b, c, d) of the tile hit, a·x + b·y + c·z = d (unit normal, c > 0);
            # rays leaving the grid keep the nearest edge tile's plane, as ground_height does.
            hit = o[:2] + lam[:, None] * d[:, :2]
            tiles = np.asarray(spec.tile_of(hit))  # type: ignore[union-attr]
            i = np.clip(tiles[:, 0], 0, planes.shape[0] - 1)
            j = np.clip(tiles[:, 1], 0, planes.shape[1] - 1)
            normal, offset = planes[i, j, :3], planes[i, j, 3]
            denom = np.einsum("ij,ij->i", normal, d)
            down = denom < -1e-9  # the ray approaches the plane from above
            new = (offset - normal @ o) / np.where(down, denom, -1.0)
            lam = np.where(valid & down & (new > 0), new, lam)
    valid &= lam > 0
    points = o + lam[:, None] * d
    points[~valid] = np.nan
    return points, valid


@dataclass(frozen=True, slots=True)
class BevMeasurement:
    """Row-aligned BEV measurements of image boxes.

    Attributes
    ----------
    xy
        ``(N, 2)`` estimated car centre [m] (NaN where ``valid`` is False).
    bottom
        ``(N, 3)`` ground point under the bottom-edge centre of the box (the near face) [m].
    range, bearing
        ``(N,)`` distance [m] and bearing [rad] of the centre from the BEV origin.
    valid
        ``(N,)`` False where the box's bottom edge lies at or above the horizon.
    """

    xy: FloatArray
    bottom: FloatArray
    range: FloatArray
    bearing: FloatArray
    valid: NDArray[np.bool_]


def boxes_to_bev(bbox2d: ArrayLike, P2: ArrayLike, centre_offset: float | ArrayLike, planes: FloatArray | None = None,
                 spec: object | None = None, height: float = -CAMERA_HEIGHT) -> BevMeasurement:
    """BEV car centres of image boxes ``(N, 4)`` = x1, y1, x2, y2 [px].

    Range: the ray through the bottom-edge centre ((x1 + x2)/2, y2) meets the ground (flat at
    ``height``, or the tile ``planes``). Bearing: that same ray, i.e. the box's horizontal centre.
    Centre: the ground point pushed ``centre_offset`` metres farther along the line of sight from
    the BEV origin (the bottom edge sees the car's near face, not its centre); one offset for all
    boxes or one per box.
    """
    box = np.asarray(bbox2d, np.float64).reshape(-1, 4)
    origin, dirs = camera_rays(P2, 0.5 * (box[:, 0] + box[:, 2]), box[:, 3])
    bottom, valid = intersect_ground(origin, dirs, planes, spec, height)
    r0 = np.hypot(bottom[:, 0], bottom[:, 1])
    bearing = np.arctan2(bottom[:, 1], bottom[:, 0])
    rng = r0 + centre_offset
    xy = np.column_stack([rng * np.cos(bearing), rng * np.sin(bearing)])
    return BevMeasurement(xy, bottom, rng, bearing, valid)


def height_bev(bbox2d: ArrayLike, P2: ArrayLike, car_height: float, centre_offset: float | ArrayLike = 0.0
               ) -> BevMeasurement:
    """BEV car centres of image boxes ``(N, 4)`` from their pixel height (no ground involved).

    Depth along the optical axis Z = f_y·``car_height``/(y2 − y1) (f_y = P2[1, 1]: the rectified
    camera has no rotation, so a vertical extent H at depth Z spans f_y·H/Z rows). The near face is
    the point at that depth on the ray through the bottom-edge centre ((x1 + x2)/2, y2), the same
    ray as :func:`boxes_to_bev`, so both give the same bearing; ``bottom`` is that point (where the
    wheels touch the road if the range is right, the ground height it implies otherwise). Range is
    the horizontal distance of the near face from the BEV origin plus ``centre_offset``.
    ``valid`` is False for boxes without height. Whether the box's top and bottom are real edges
    (not the image border) is the caller's business (:func:`truncation`).
    """
    box = np.asarray(bbox2d, np.float64).reshape(-1, 4)
    origin, dirs = camera_rays(P2, 0.5 * (box[:, 0] + box[:, 2]), box[:, 3])
    pixel_height = box[:, 3] - box[:, 1]
    valid = pixel_height > 0
    depth = float(np.asarray(P2, np.float64).reshape(3, 4)[1, 1]) * car_height / np.where(valid, pixel_height, 1.0)
    near = origin + depth[:, None] * dirs
    near[~valid] = np.nan
    r0 = np.hypot(near[:, 0], near[:, 1])
    bearing = np.arctan2(near[:, 1], near[:, 0])
    rng = r0 + centre_offset
    xy = np.column_stack([rng * np.cos(bearing), rng * np.sin(bearing)])
    return BevMeasurement(xy, near, rng, bearing, valid)


def range_std(rng: ArrayLike, floor: float, ratio: float, quadratic: float) -> FloatArray:
    """Std [m] along the line of sight at range ``rng``: √(floor² + (ratio·r)² + (quadratic·r²)²).

    One form for both ranges, so that the fit (not the code) decides which term matters: a ground
    range's row error grows as r² (module docstring), a height range's relative error is constant
    (∝ r) with a floor from the box's pixel noise on near cars.
    """
    r = np.asarray(rng, np.float64)
    return np.sqrt(floor**2 + (ratio * r) ** 2 + (quadratic * r * r) ** 2)


@dataclass(frozen=True, slots=True)
class RangeFusion:
    """Row-aligned result of :func:`fuse_ranges`.

    Attributes
    ----------
    range, std
        ``(N,)`` range [m] and its std along the line of sight [m] (NaN where ``source`` is none).
    source
        ``(N,)`` int8, one of the ``SOURCE_*`` codes: fused, ground only (no usable height), height
        only (no usable ground intersection), height after a disagreement, or none.
    disagreement
        ``(N,)`` (ground − height) / √(σ_g² + σ_h²) where both exist, else NaN.
    """

    range: FloatArray
    std: FloatArray
    source: NDArray[np.int8]
    disagreement: FloatArray


def fuse_ranges(ground: ArrayLike, ground_std: ArrayLike, ground_ok: ArrayLike, height: ArrayLike,
                height_std: ArrayLike, height_ok: ArrayLike, gate: float) -> RangeFusion:
    """Inverse-variance combination of the ground and the height range, robust to gross disagreement.

    Where both exist: r = (r_g/σ_g² + r_h/σ_h²)/(1/σ_g² + 1/σ_h²), σ = (1/σ_g² + 1/σ_h²)^(−1/2),
    treating the two errors as independent (on scenes 10–20 their correlation within the 3-σ cores
    is +0.1..+0.4, from the shared bottom row; the fitted stds already cover the fused spread, see
    :mod:`plugins.detectors.mono3d.calibrate`).

    Robust choice: if |r_g − r_h| > ``gate``·√(σ_g² + σ_h²), at least one of them lies outside the
    Gaussian core its std was fitted to (the fits trim at 3 σ), and averaging two inconsistent
    numbers gives a third that is neither. Then the height range alone is used with its own std.
    Why height: on scenes 10–20 these disagreements are bottom edges close to the horizon (ground
    range tens of metres too far, often an occluded bottom or a crest), and the height range was
    the closer one in about 80 % of them; the ground range has no comparable failure the height
    range catches. Where only one range exists, it is used alone.
    """
    rg, sg, okg = np.asarray(ground, np.float64), np.asarray(ground_std, np.float64), np.asarray(ground_ok, bool)
    rh, sh, okh = np.asarray(height, np.float64), np.asarray(height_std, np.float64), np.asarray(height_ok, bool)
    both = okg & okh
    with np.errstate(invalid="ignore", divide="ignore"):
        wg, wh = 1.0 / sg**2, 1.0 / sh**2
        fused = (wg * rg + wh * rh) / (wg + wh)
        fused_std = 1.0 / np.sqrt(wg + wh)
        z = np.where(both, (rg - rh) / np.hypot(sg, sh), np.nan)
    disagree = both & (np.abs(np.nan_to_num(z)) > gate)
    agree = both & ~disagree
    source = np.select([agree, disagree, okh & ~okg, okg & ~okh],
                       [SOURCE_FUSED, SOURCE_DISAGREE, SOURCE_HEIGHT, SOURCE_GROUND], SOURCE_NONE).astype(np.int8)
    use_height = disagree | (okh & ~okg)
    rng = np.select([agree, use_height, okg & ~okh], [fused, rh, rg], np.nan)
    std = np.select([agree, use_height, okg & ~okh], [fused_std, sh, sg], np.nan)
    return RangeFusion(rng, std, source, z)


#: Smallest KITTI tracking image (drives of 2011_09_28: 1224×370 px). Calibration files do not
#: state the image size (it is nominal in :class:`~framework.types.Calibration`), so truncation is
#: judged against the smallest image any KITTI camera-2 frame has.
KITTI_MIN_IMAGE = (1224, 370)


class Truncation(NamedTuple):
    """Which image borders cut each box, ``(N,)`` bool each."""

    bottom: NDArray[np.bool_]  #: the bottom edge is the image's: range from the ground is an upper bound
    side: NDArray[np.bool_]  #: the left or right edge is the image's: the bearing is biased
    top: NDArray[np.bool_]  #: the top edge is the image's: the pixel height is a lower bound


def truncation(bbox2d: ArrayLike, image_size: tuple[int, int] = (1242, 375), margin: float = 6.0) -> Truncation:
    """Which boxes the image border cuts at the bottom, a side, the top.

    Why it matters: a box cut at the bottom no longer shows where the car meets the road, so its
    ground range is only an upper bound (nearly every car within ~6 m); a box cut at the bottom or
    the top no longer spans the car, so its pixel height (:func:`height_bev`) says nothing; a box
    cut at a side has its centre shifted towards the image, so its bearing is biased. The detector
    gives such boxes their own range and noise. The border is ``margin`` px inside
    min(image_size, :data:`KITTI_MIN_IMAGE`) (row 0 for the top, the same in every image).
    """
    box = np.asarray(bbox2d, np.float64).reshape(-1, 4)
    width = min(image_size[0], KITTI_MIN_IMAGE[0])
    height = min(image_size[1], KITTI_MIN_IMAGE[1])
    bottom = box[:, 3] >= height - margin
    side = (box[:, 0] <= margin) | (box[:, 2] >= width - margin)
    top = box[:, 1] <= margin
    return Truncation(bottom, side, top)


def radial_covariance(bearing: ArrayLike, std_along: ArrayLike, std_across: ArrayLike) -> FloatArray:
    """``(N, 2, 2)`` x-y covariances with principal axes along and across the line of sight.

    Σ = σ_r²·e·eᵀ + σ_t²·n·nᵀ with e = (cos φ, sin φ) the line of sight and n ⟂ e.
    """
    phi = np.asarray(bearing, np.float64).ravel()
    c, s = np.cos(phi), np.sin(phi)
    vr = np.broadcast_to(np.asarray(std_along, np.float64), phi.shape) ** 2
    vt = np.broadcast_to(np.asarray(std_across, np.float64), phi.shape) ** 2
    out = np.empty((len(phi), 2, 2))
    out[:, 0, 0] = vr * c * c + vt * s * s
    out[:, 1, 1] = vr * s * s + vt * c * c
    out[:, 0, 1] = out[:, 1, 0] = (vr - vt) * c * s
    return out


def along_across(xy_true: ArrayLike, xy_measured: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Errors (true − measured) along and across the measured line of sight, ``(N,)`` each [m]."""
    t = np.asarray(xy_true, np.float64).reshape(-1, 2)
    m = np.asarray(xy_measured, np.float64).reshape(-1, 2)
    phi = np.arctan2(m[:, 1], m[:, 0])
    e = np.column_stack([np.cos(phi), np.sin(phi)])
    d = t - m
    return d[:, 0] * e[:, 0] + d[:, 1] * e[:, 1], -d[:, 0] * e[:, 1] + d[:, 1] * e[:, 0]
