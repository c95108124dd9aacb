"""Velodyne sweeps → BEV points and laser ring indices (SPEC §1.6 "Lidar occlusion", §1.8 step 1).

Why this module: the ground fit and the occlusion image both work in the project's BEV frame
(x forward, y left, z up, origin at the camera, see :mod:`framework.types`), and the occlusion
image is indexed by laser ring. A KITTI ``.bin`` sweep carries no ring column, but the HDL-64E
driver writes the points laser by laser, each laser's points in azimuth order, so the rings can
be recovered from the ordering alone (SPEC §1.6: "KITTI-specific because it relies on laser
ordering").
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from framework.types import RECT_TO_BEV, Calibration

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Number of lasers of the KITTI Velodyne HDL-64E.
N_RINGS = 64
#: Fewest rings the ordering rule must find to be trusted (SPEC §1.6: "at least 56 rings").
MIN_RINGS = 56
#: More rings than N_RINGS + this means the file order is not the laser order (our addition).
MAX_EXTRA_RINGS = 2
#: Ring starts closer than this many points to the next start are noise at y ≈ 0 (SPEC §1.6).
MIN_SPLIT_GAP = 3


def ring_elevations() -> FloatArray:
    """``(64,)`` nominal elevation [rad] of every ring, ring 0 highest (SPEC §1.6).

    Upper block (r < 32): 3 − r/3 degrees. Lower block (r ≥ 32): downward in 0.5° steps from
    −7.83°.
    """
    r = np.arange(N_RINGS, dtype=np.float64)
    deg = np.where(r < 32, 3.0 - r / 3.0, -7.83 - 0.5 * (r - 32.0))
    return np.radians(deg)


def velodyne_to_bev(points: ArrayLike, calibration: Calibration) -> FloatArray:
    """``(M, 3)`` float64 BEV coordinates (x forward, y left, z up, origin camera) of a sweep.

    The chain is velodyne → rectified camera (:attr:`Calibration.velo_to_rect`) → BEV
    (:data:`RECT_TO_BEV`), as everywhere else in the project, so the ground lies near
    z = −1.65 (the v2 convention of SPEC "Conventions"; the camera is 1.65 m above the road).

    Parameters
    ----------
    points
        ``(M, 4)`` float32 velodyne points (x, y, z, reflectance) as read by
        :func:`framework.kitti.lidar.read_velodyne`; ``(M, 3)`` is accepted too.
    calibration
        The sequence's calibration.
    """
    pts = np.asarray(points)
    if pts.ndim != 2 or pts.shape[1] < 3:
        raise ValueError(f"velodyne_to_bev expects (M, 4) points, got shape {pts.shape}")
    m = np.ascontiguousarray(RECT_TO_BEV @ calibration.velo_to_rect)
    out = np.empty((len(pts), 3))
    _transform_kernel(pts, m, out)
    return out


@njit(cache=True)
def _transform_kernel(pts: NDArray, m: NDArray, out: NDArray) -> None:
    """``out = m[:3, :3] · p + m[:3, 3]`` per point, in float64 (one pass, no temporaries)."""
    for k in range(pts.shape[0]):
        x, y, z = float(pts[k, 0]), float(pts[k, 1]), float(pts[k, 2])
        for r in range(3):
            out[k, r] = m[r, 0] * x + m[r, 1] * y + m[r, 2] * z + m[r, 3]


def laser_rings(points: ArrayLike) -> IntArray:
    """``(M,)`` int64 ring index (0 = highest laser) of every point of one KITTI sweep.

    Ordering rule (SPEC §1.6): a new ring starts wherever the sign of y increases between
    consecutive points (negative → zero or positive, zero → positive; in KITTI files each laser's
    points run counter-clockwise starting straight ahead, so this happens once per laser, at
    azimuth 0). Jitter around y = 0 gives clusters of such starts a point or two apart; of two
    starts fewer than :data:`MIN_SPLIT_GAP` points apart the **earlier** is dropped, so a
    cluster counts once, at its last start (see :func:`_ring_starts`). Rings beyond 63 (at most
    :data:`MAX_EXTRA_RINGS` spurious ones) are clipped to 63.

    Decision: the sign rule and the keep-the-later thinning are what the authors' code does
    (v2 ``occlusion.py``, ``np.diff(np.sign(y)) > 0`` then ``np.diff(starts) > 2``); with them our
    occlusion image of the real scene-0 sweeps equals the one their code makes from the same
    points and the same y (docs/pdfmht_vs_authors.md D10). We apply the rule to the velodyne y of
    the raw sweep (the caller's choice, see below), the sensor's own azimuth 0, where theirs uses
    the camera-frame y of the transformed points: that moves a few points near azimuth 0 between
    neighbouring rings and is the one remaining difference in tile visibility (mean 2e−5 on
    scene 0).

    Fallback: if the rule finds fewer than :data:`MIN_RINGS` rings (a cropped cloud; SPEC §1.6
    requires 56), or more than 64 + :data:`MAX_EXTRA_RINGS` (the order is evidently not the laser
    order, e.g. a shuffled or re-sorted cloud; our addition), each point gets the ring whose
    nominal elevation (:func:`ring_elevations`) is nearest to its own, ``atan2(z, hypot(x, y))``.
    That is only approximate (the HDL-64E's true elevations differ from the nominal ones by up to
    ~0.4°, about one ring spacing in the upper block; on the real frames about 70–80 % of points
    land within one ring of the true one) but keeps the occlusion image usable.

    Parameters
    ----------
    points
        ``(M, ≥3)`` points in file order. Velodyne coordinates are intended: the sign rule only
        uses y (left in both the velodyne and BEV frames), but the elevation fallback assumes the
        origin at the sensor.
    """
    pts = np.asarray(points)
    if pts.ndim != 2 or pts.shape[1] < 3:
        raise ValueError(f"laser_rings expects (M, ≥3) points, got shape {pts.shape}")
    n = len(pts)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    starts = _ring_starts(pts[:, 1])
    if MIN_RINGS <= len(starts) <= N_RINGS + MAX_EXTRA_RINGS:
        marks = np.zeros(n, dtype=np.int64)
        marks[starts[1:]] = 1
        return np.minimum(np.cumsum(marks), N_RINGS - 1)
    return rings_by_elevation(pts)


def _ring_starts(y: ArrayLike) -> IntArray:
    """First point index of every ring found in the y sequence ``y (M,)``, M ≥ 1, ascending.

    Candidates are index 0 and every index where the sign of y increases. A candidate is kept
    only when the next candidate (or the end, M) is at least :data:`MIN_SPLIT_GAP` points after
    it, i.e. the earlier of two close starts is dropped, as in the authors' code. That can drop
    index 0 itself (a start at index 1 or 2); the authors' code then leaves those leading points
    out of every ring, we put them into ring 0 instead (:func:`laser_rings` numbers rings from
    the second kept start on), so that every point keeps a valid ring.
    """
    sign = np.sign(np.asarray(y, dtype=np.float64))
    rises = np.flatnonzero(np.diff(sign) > 0) + 1
    candidates = np.concatenate(([0], rises, [len(sign)]))
    return candidates[:-1][np.diff(candidates) >= MIN_SPLIT_GAP]


def rings_by_elevation(points: ArrayLike) -> IntArray:
    """``(M,)`` ring of nearest nominal elevation (the fallback of :func:`laser_rings`)."""
    pts = np.asarray(points, dtype=np.float64)
    elev = np.arctan2(pts[:, 2], np.hypot(pts[:, 0], pts[:, 1]))
    table = ring_elevations()[::-1]  # ascending
    idx = np.clip(np.searchsorted(table, elev), 1, N_RINGS - 1)
    nearer_low = (elev - table[idx - 1]) < (table[idx] - elev)
    ascending = np.where(nearer_low, idx - 1, idx)
    return (N_RINGS - 1 - ascending).astype(np.int64)
