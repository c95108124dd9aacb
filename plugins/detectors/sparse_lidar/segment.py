"""Per-ring preparation and segmentation of a sparse lidar sweep (SPEC §5.2 steps 1–5).

Why per ring: one laser of a spinning lidar draws one curve through the scene, ordered by azimuth.
Along that curve an object is a run of returns whose neighbours lie close together, so a car can be
cut out by a distance threshold alone, without a learned model (paper, "Detector Fusion"). This
module turns the points of one ring into such runs ("segments") and says which of them are ground
or too high to be a car; :mod:`.rectangle` fits and bounds a rectangle to each survivor.

Frames. Input points are in the project's BEV frame (x forward, y left, z up, origin at the camera,
ground near z = −1.65; :func:`framework.lidar.points.velodyne_to_bev`). The field-of-view test is
made there, as SPEC §5.2 states it for the camera. Everything angular (azimuth order, occlusion,
the rectangle's visible sides) is computed in the *sensor-centred* BEV frame: the same axes shifted
so that the velodyne origin (about 0.27–0.33 m behind the camera) is at (0, 0), because rays start
at the sensor, not at the camera. The authors worked in the velodyne frame; this differs from it
only by the small velodyne→camera rotation (< 1°), which we ignore.

Decisions where SPEC §5.2 is silent or the sources disagree:

* **Gap 0.4 m, not 0.45 m.** The paper says "less than .4 meters distance", the authors' code uses
  0.45 m. We follow the paper (:data:`SEGMENT_GAP`); ``detector.segment_gap=0.45`` restores the code.
* **Height filter relative to the fitted ground.** The code keeps z > −0.3 m above the nominal flat
  road (camera height 1.65 m); we use the per-tile ground planes, which is what "height" means
  everywhere else in SPEC §5.2 and stays right on sloped roads.
* **Azimuth order by sorting** instead of rotating the file order: KITTI files run counter-clockwise
  from straight ahead (so the camera's view wraps around the file end), the simulator writes
  clockwise; sorting serves both and costs ~30 µs per ring.
* **One concave split per segment**, as in the code (not recursive).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from framework.geometry.grid import GridSpec

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Largest distance [m] between consecutive returns of one segment (paper: 0.4 m; code: 0.45 m).
SEGMENT_GAP = 0.4
#: Fewest returns a segment needs (SPEC §5.2 step 3).
MIN_SEGMENT_POINTS = 3
#: A segment is split at its deepest concave return if it lies farther than this [m] from the chord
#: between its ends (SPEC §5.2 step 3).
CONCAVE_SPLIT = 1.0
#: Field of view: |y| < x·tan(image half-angle + FOV_MARGIN_ANGLE) + FOV_MARGIN (SPEC §5.2 step 1).
FOV_MARGIN_ANGLE = 0.1
FOV_MARGIN = 2.0
#: Returns lower than this [m] above the ground are dropped (SPEC §5.2 step 1).
MIN_POINT_HEIGHT = -0.3
#: A segment whose highest return is less than this [m] above the ground at its mean is ground (step 4).
GROUND_MAX_HEIGHT = 0.3
#: Segments whose mean is this high [m] above the ground or higher are not cars (step 5).
MAX_MEAN_HEIGHT = 2.0


class RingProfile:
    """The returns of one ring inside the camera's view, sorted by azimuth around the sensor.

    Attributes
    ----------
    xy
        ``(n, 2)`` sensor-centred BEV positions [m] (sensor at the origin), azimuth ascending.
    z
        ``(n,)`` BEV height [m] (camera frame, ground near −1.65).
    bearing
        ``(n,)`` azimuth [rad] seen from the sensor, ascending (counter-clockwise).
    distance
        ``(n,)`` horizontal range [m] from the sensor.
    tan_elevation
        The ring's beam slope dz/d(range) seen from the sensor, the median over the kept returns,
        used to march the beam down to the ground where it returned nothing. Measured in view, not
        over the whole ring, because in the camera-based BEV frame the laser's cone is tilted by
        up to ~1° (calibration pitch): on frame 2 of the real object frames ring 16 slopes −0.065
        ahead but −0.033 over the full circle.
    """

    __slots__ = ("bearing", "distance", "tan_elevation", "xy", "z")

    def __init__(self, xy: FloatArray, z: FloatArray, bearing: FloatArray, distance: FloatArray,
                 tan_elevation: float) -> None:
        self.xy = xy
        self.z = z
        self.bearing = bearing
        self.distance = distance
        self.tan_elevation = tan_elevation

    def __len__(self) -> int:
        return len(self.z)


def ring_profile(points_bev: NDArray, sensor: NDArray, tan_view: float, planes: NDArray, grid: GridSpec,
                 fov_margin: float = FOV_MARGIN, min_height: float = MIN_POINT_HEIGHT) -> RingProfile:
    """Select and order one ring's returns (SPEC §5.2 step 1).

    Kept: x > 0, |y| < x·``tan_view`` + ``fov_margin`` (camera frame) and more than ``min_height``
    above the ground plane of the return's tile; ordered by azimuth around the sensor.

    Parameters
    ----------
    points_bev
        ``(m, ≥3)`` the ring's points in the BEV frame (camera origin), any order.
    sensor
        ``(3,)`` velodyne origin in the BEV frame.
    tan_view
        tan(image half-angle + 0.1 rad): the field-of-view slope, applied in the camera frame.
    planes, grid
        Per-tile ground planes (:func:`framework.lidar.ground.fit_ground`) and their grid.
    fov_margin, min_height
        The +2 m lateral margin of the view test and the lowest kept height above ground [m].
    """
    pts = np.ascontiguousarray(np.asarray(points_bev, dtype=np.float64)[:, :3])
    xy, z, bearing, distance, tan_e = _profile_kernel(
        pts, np.ascontiguousarray(sensor, dtype=np.float64), float(tan_view), float(fov_margin), float(min_height),
        np.ascontiguousarray(planes, dtype=np.float64), grid.x0, grid.y0, grid.tile)
    return RingProfile(xy, z, bearing, distance, tan_e)


@njit(cache=True)
def ground_elevation(planes: NDArray, x0: float, y0: float, tile: float, x: float, y: float) -> float:
    """Ground elevation at BEV (x, y): :func:`framework.lidar.ground.ground_height` for one point, in numba.

    Same rule: the plane of the point's tile, the nearest edge tile's plane outside the grid, and the
    same formula d − a·x − b·y (undivided by c, as the authors' code; see that function).
    """
    i = min(max(int(math.floor((x - x0) / tile)), 0), planes.shape[0] - 1)
    j = min(max(int(math.floor((y - y0) / tile)), 0), planes.shape[1] - 1)
    p = planes[i, j]
    return p[3] - p[0] * x - p[1] * y


@njit(cache=True)
def ground_elevations(planes: NDArray, x0: float, y0: float, tile: float, xy: NDArray) -> NDArray:
    """``(n,)`` :func:`ground_elevation` of BEV positions ``xy (n, 2)``."""
    out = np.empty(xy.shape[0])
    for k in range(xy.shape[0]):
        out[k] = ground_elevation(planes, x0, y0, tile, xy[k, 0], xy[k, 1])
    return out


@njit(cache=True)
def _profile_kernel(pts: NDArray, sensor: NDArray, tan_view: float, fov_margin: float, min_height: float,
                    planes: NDArray, x0: float, y0: float, tile: float
                    ) -> tuple[NDArray, NDArray, NDArray, NDArray, float]:
    """Filter, shift to the sensor and sort one ring (see :func:`ring_profile`)."""
    n = pts.shape[0]
    sx, sy, sz = sensor[0], sensor[1], sensor[2]
    slope = np.empty(n)
    n_slope = 0
    idx = np.empty(n, dtype=np.int64)
    m = 0
    for k in range(n):
        x, y, z = pts[k, 0], pts[k, 1], pts[k, 2]
        d = math.hypot(x - sx, y - sy)
        if d <= 0.5 or x <= 0 or abs(y) >= x * tan_view + fov_margin:
            continue  # (a return at the sensor itself carries no direction)
        if z - ground_elevation(planes, x0, y0, tile, x, y) > min_height:
            idx[m] = k
            m += 1
            slope[n_slope] = (z - sz) / d
            n_slope += 1
    tan_e = np.median(slope[:n_slope]) if n_slope > 0 else 0.0
    bearing = np.empty(m)
    for q in range(m):
        k = idx[q]
        bearing[q] = math.atan2(pts[k, 1] - sy, pts[k, 0] - sx)
    order = np.argsort(bearing, kind="mergesort")
    xy = np.empty((m, 2))
    z_out = np.empty(m)
    b_out = np.empty(m)
    d_out = np.empty(m)
    for q in range(m):
        k = idx[order[q]]
        xy[q, 0] = pts[k, 0] - sx
        xy[q, 1] = pts[k, 1] - sy
        z_out[q] = pts[k, 2]
        b_out[q] = bearing[order[q]]
        d_out[q] = math.hypot(xy[q, 0], xy[q, 1])
    return xy, z_out, b_out, d_out, tan_e


@njit(cache=True)
def _d2(xy: NDArray, i: int, j: int) -> float:
    dx = xy[i, 0] - xy[j, 0]
    dy = xy[i, 1] - xy[j, 1]
    return dx * dx + dy * dy


@njit(cache=True)
def _gap_segments(xy: NDArray, gap: float) -> tuple[NDArray, int]:
    """Step 1 of :func:`segment_ring`: the raw segment index of every return (−1 outlier) and the last index."""
    n = xy.shape[0]
    gap2 = gap * gap
    raw = np.full(n, -1, dtype=np.int64)
    seg = 0
    raw[0] = 0
    last_kept = 0
    for k in range(1, n):
        if _d2(xy, k, last_kept) <= gap2:
            raw[k] = seg
            last_kept = k
        elif k + 1 < n and _d2(xy, k, k + 1) > gap2 and _d2(xy, last_kept, k + 1) <= gap2:
            raw[k] = -1  # single-point outlier between two close returns
        else:
            seg += 1
            raw[k] = seg
            last_kept = k
    return raw, seg


@njit(cache=True)
def _deepest_return(xy: NDArray, kept: NDArray, pos: int, end: int) -> tuple[float, float, int]:
    """Step 3 of :func:`segment_ring` for returns ``kept[pos:end]``: (chord length, depth × chord, its index).

    The chord runs from the mean of the first two to the mean of the last two returns; the depth is
    the signed distance behind it (away from the sensor) times the chord length.
    """
    i0, i1, j1, j0 = kept[pos], kept[pos + 1], kept[end - 2], kept[end - 1]
    bx = 0.5 * (xy[i0, 0] + xy[i1, 0])
    by = 0.5 * (xy[i0, 1] + xy[i1, 1])
    ex = 0.5 * (xy[j0, 0] + xy[j1, 0])
    ey = 0.5 * (xy[j0, 1] + xy[j1, 1])
    # line u·x + v·y = c through the chord; positive side = away from the sensor
    u = ey - by
    v = bx - ex
    c = ey * bx - ex * by
    chord = math.hypot(u, v)
    best = -math.inf
    split = -1
    for q in range(pos, end):
        depth = u * xy[kept[q], 0] + v * xy[kept[q], 1] - c
        if depth > best:
            best = depth
            split = q
    return chord, best, split


@njit(cache=True)
def segment_ring(xy: NDArray, gap: float, min_points: int, concave_split: float
                 ) -> tuple[NDArray, NDArray, NDArray]:
    """Cut one azimuth-ordered ring into segments (SPEC §5.2 steps 2–3).

    1. Walk the returns in azimuth order; a return farther than ``gap`` from the last kept return of
       the current segment starts a new one, unless it is a *single-point outlier*: far from both
       its neighbours while those two are within ``gap`` of each other (a spurious return, e.g. a
       beam through a window or a mixed pixel at an edge, must not cut a car in two). Outliers
       belong to no segment.
    2. Segments with fewer than ``min_points`` returns are dropped.
    3. A segment is split once at its deepest *concave* return (the one farthest behind the chord
       from the mean of its first two to the mean of its last two returns, seen from the sensor)
       if that depth exceeds ``concave_split``: two objects side by side, e.g. a car in front of a
       wall, form such a notch, while a single convex object never does. Each part is kept if it
       still has ``min_points`` returns.

    Parameters
    ----------
    xy
        ``(n, 2)`` sensor-centred positions in azimuth order.

    Returns
    -------
    member
        ``(n,)`` segment index of every return, −1 for outliers and dropped segments.
    first, last
        ``(S,)`` index (into ``xy``) of each segment's first and last return; the segment's returns
        are those between them with ``member == s``.
    """
    n = xy.shape[0]
    member = np.full(n, -1, dtype=np.int64)
    if n == 0:
        return member, np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    raw, seg = _gap_segments(xy, gap)
    kept = np.empty(n, dtype=np.int64)
    m = 0
    for k in range(n):
        if raw[k] >= 0:
            kept[m] = k
            m += 1
    first = np.empty(2 * (seg + 1), dtype=np.int64)
    last = np.empty(2 * (seg + 1), dtype=np.int64)
    n_out = 0
    pos = 0
    while pos < m:
        s = raw[kept[pos]]
        end = pos
        while end < m and raw[kept[end]] == s:
            end += 1
        count = end - pos
        if count >= min_points:
            chord, best, split = _deepest_return(xy, kept, pos, end)
            if chord > 0 and best > concave_split * chord:
                pieces = ((pos, split), (split, end))
            else:
                pieces = ((pos, end), (end, end))
            for lo, hi in pieces:
                if hi - lo >= min_points:
                    for q in range(lo, hi):
                        member[kept[q]] = n_out
                    first[n_out] = kept[lo]
                    last[n_out] = kept[hi - 1]
                    n_out += 1
        pos = end
    return member, first[:n_out], last[:n_out]


@njit(cache=True)
def _classify_kernel(xy: NDArray, z: NDArray, member: NDArray, n_segments: int, sensor: NDArray, planes: NDArray,
                     x0: float, y0: float, tile: float, ground_max_height: float, max_mean_height: float
                     ) -> tuple[NDArray, NDArray]:
    mean = np.zeros((n_segments, 3))
    top = np.full(n_segments, -np.inf)
    count = np.zeros(n_segments)
    for k in range(member.shape[0]):
        s = member[k]
        if s >= 0:
            mean[s, 0] += xy[k, 0]
            mean[s, 1] += xy[k, 1]
            mean[s, 2] += z[k]
            count[s] += 1.0
            top[s] = max(top[s], z[k])
    is_ground = np.zeros(n_segments, dtype=np.bool_)
    keep = np.zeros(n_segments, dtype=np.bool_)
    for s in range(n_segments):
        if count[s] == 0:
            continue
        elevation = ground_elevation(planes, x0, y0, tile, mean[s, 0] / count[s] + sensor[0],
                                     mean[s, 1] / count[s] + sensor[1])
        is_ground[s] = top[s] - elevation < ground_max_height
        keep[s] = not is_ground[s] and mean[s, 2] / count[s] - elevation < max_mean_height
    return is_ground, keep


def classify_segments(profile: RingProfile, member: IntArray, first: IntArray, sensor: NDArray, planes: NDArray,
                      grid: GridSpec, ground_max_height: float = GROUND_MAX_HEIGHT,
                      max_mean_height: float = MAX_MEAN_HEIGHT) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """``(is_ground, keep)`` per segment (SPEC §5.2 steps 4–5).

    Ground: the highest return is less than ``ground_max_height`` above the ground elevation at the
    segment's mean position. Keep: not ground, and the mean height above that elevation is below
    ``max_mean_height`` (trees, signs and building faces above car height are not cars).
    """
    return _classify_kernel(profile.xy, profile.z, member, len(first), np.ascontiguousarray(sensor, dtype=np.float64),
                            np.ascontiguousarray(planes, dtype=np.float64), grid.x0, grid.y0, grid.tile,
                            float(ground_max_height), float(max_mean_height))
