"""Rectangle fit, visibility bounds and Gaussian car measurements of one ring's segments (SPEC §5.2 steps 6–8).

Why bounds and not just a fit: one laser sees at most two sides of a car, often only part of one.
A rectangle around the returns is a *lower* bound on the car; how far each unseen side can extend
follows from what the same laser saw next to the segment. If the next beam along the sweep passed
*behind* the line of a visible side, that side cannot continue there (the beam would have hit it);
if the beam was stopped *in front* of it (an occluder), the side may continue hidden. Each side so
gets an interval [seen, bound]; a uniform distribution on the interval becomes a Gaussian, and a
soft car-size prior (the "mold") turns a partly seen car into a full box measurement. Segments
that cannot give a box but are car-sized become position-only *fragments*.

Frame. Everything here is sensor-centred BEV (sensor at the origin; :mod:`.segment`). A rectangle
is (θ, a_lo, a_hi, b_lo, b_hi): axes e1 = (cos θ, sin θ), e2 = (−sin θ, cos θ) (a proper rotation,
so azimuth order is preserved) and extents a = p·e1, b = p·e2. It is *standardised* by turning θ in
quarter turns until b_lo > 0 and, if possible, a_lo > 0: then the side b = b_lo ("face B") faces
the sensor, the side a = a_lo ("face A") does too when a_lo > 0 (an L view, corner (a_lo, b_lo)
nearest), and the sides a_hi, b_hi are hidden. Face B lies clockwise (lower azimuth) of the corner,
face A counter-clockwise.

Decisions where SPEC §5.2 is silent (each a named constant below):

* **Visible-area objective**: the area of the rectangle that the beams crossed before reaching the
  returns: the polygon between the returns (in azimuth order) and the points where the beams to
  the first and last return enter the rectangle, along its near boundary (the L, or face B alone).
  A rectangle that hugs the returns has none; a misoriented one has a wedge of free space.
* **Search**: θ₀ = bearing of the last return; 5 angles θ₀ + jπ/10 over a quarter turn, then best
  ± r for r = π/20, π/40, ... down to the first r ≤ 0.03 rad (13 evaluations; the code stops one
  halving earlier, at 0.039 rad).
* **Occlusion map, simplified**: instead of the code's piecewise-angular list of segment ends, the
  ring's own returns are the map: walking the sweep outward from a segment end, every beam is
  intersected with the line of the side being bounded. A return more than
  :data:`SURFACE_TOLERANCE` behind the crossing bounds the side there; a return in front (or on
  the line, possibly the same object) lets it continue. Where the sweep has missing beams (no
  return for more than :data:`MISSING_BEAM_FACTOR` azimuth steps), one virtual beam just past
  the last return is tested with the ring's ground-hit distance (SPEC §5.2 step 7: a ray march on
  the ground planes every 2 m from 4 m out); a beam that never meets the ground (upper lasers)
  saw free space to infinity. The code additionally ends the march where the beam is 2.1 m above
  the ground; we do not, because the side being bounded belongs to an object this very beam hit
  at that height. The sweep's ends (the field of view) do not bound.
* **Resolution correction** exactly as SPEC §5.2 step 8, with the segment gap of the detector
  (0.4 m) in the thresholds: jump = 0.0062·(u² + v²)/u (u = distance of the side's line from the
  sensor less 2 cm, v = position of the bound along it); unbounded if jump > 2·gap, +2·gap if
  jump > 1.5·gap.
* **Face visibility**: a face counts as seen only if it subtends at least
  :data:`VISIBILITY_CUTOFF` (about one azimuth step); a face seen edge-on does not pin its side.
* **Noise floor**: every side's interval variance gets :data:`POINT_NOISE_STD`² added (range noise
  and fit error), so that pinned sides still give a positive-definite covariance; the heading gets
  a fixed standard deviation (the bounds say nothing about it; the code set its variance to 0).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

HALF_PI = 0.5 * math.pi
#: Coordinates closer than this [m] to a frame axis count as on it (guards the divisions by them).
EPS = 1e-9
#: Orientation search (SPEC §5.2 step 6): initial angles over [0, π/2), final resolution [rad].
SEARCH_ANGLES = 5
SEARCH_FINAL_RESOLUTION = 0.03
#: Smallest rectangle edge [m] (SPEC §5.2 step 6).
MIN_EDGE = 0.05
#: Lidar-resolution correction: jump = RESOLUTION_CORRECTION·(u² + v²)/u (SPEC §5.2 step 8; twice the
#: HDL-64E azimuth step of 0.0031 rad, "in case of a point outlier/failure").
RESOLUTION_CORRECTION = 0.0062
#: Azimuth step of one laser [rad] (half of RESOLUTION_CORRECTION; KITTI measures ~0.0029 at 10 Hz).
AZIMUTH_STEP = 0.0031
#: Jump above JUMP_UNBOUNDED·gap → side unbounded; above JUMP_PENALTY·gap → +2·gap (SPEC §5.2 step 8).
JUMP_UNBOUNDED = 2.0
JUMP_PENALTY = 1.5
#: u is shrunk by this before the correction [m] (authors' code), and floored at 1 mm.
JUMP_U_SHRINK = 0.02
#: Unbounded sides extend this far [m] beyond the seen edge (SPEC §5.2 "Full detection").
MAX_UNSEEN = 12.0
#: A return within this [m] behind a side's line may be that side itself and does not bound it (ours).
SURFACE_TOLERANCE = 0.2
#: Consecutive returns farther apart than this many azimuth steps have missing beams between them (ours).
MISSING_BEAM_FACTOR = 1.8
#: A face narrower than this [rad] (≈ one azimuth step) is seen edge-on, i.e. not seen (authors' code).
VISIBILITY_CUTOFF = 0.003
#: Ground-hit table (SPEC §5.2 step 7): bearings from GROUND_HIT_BEARING0 in GROUND_HIT_BEARING_STEP steps
#: (the code's −1.35 … 1.35 rad), marched from GROUND_HIT_START in GROUND_HIT_STEP steps [m].
GROUND_HIT_BEARING0 = -1.35
GROUND_HIT_BEARING_STEP = 0.1
GROUND_HIT_BEARINGS = 28
GROUND_HIT_START = 4.0
GROUND_HIT_STEP = 2.0
#: Distance standing for "never" (the beam leaves the grid without meeting the ground) [m].
FAR = 1e3
#: Range noise + fit error added to every side's interval [m] (ours).
POINT_NOISE_STD = 0.05


# ----------------------------------------------------------------------------------------------
# rectangle fit


@njit(cache=True)
def _extents(px: NDArray, py: NDArray, theta: float) -> tuple[float, float, float, float]:
    c, s = math.cos(theta), math.sin(theta)
    a_lo = b_lo = math.inf
    a_hi = b_hi = -math.inf
    for k in range(px.shape[0]):
        a = c * px[k] + s * py[k]
        b = -s * px[k] + c * py[k]
        a_lo = min(a_lo, a)
        a_hi = max(a_hi, a)
        b_lo = min(b_lo, b)
        b_hi = max(b_hi, b)
    return a_lo, a_hi, b_lo, b_hi


@njit(cache=True)
def standard_turns(a_lo: float, a_hi: float, b_lo: float, b_hi: float) -> int:
    """Quarter turns k (θ → θ + kπ/2) making b_lo > 0 and, if possible, a_lo > 0 (see module doc).

    A turn by +π/2 maps extents (a, b) → (b, −a). With the sensor inside the rectangle (impossible
    for returns in front of it) no turn works and 0 is returned.
    """
    fallback = -1
    for k in range(4):
        if b_lo > 0:
            if a_lo > 0:
                return k
            if fallback < 0:
                fallback = k
        a_lo, a_hi, b_lo, b_hi = b_lo, b_hi, -a_hi, -a_lo
    return max(fallback, 0)


@njit(cache=True)
def visible_area(px: NDArray, py: NDArray, theta: float, a_lo: float, a_hi: float, b_lo: float) -> float:
    """Area [m²] of the rectangle the beams crossed before reaching the returns (standardised frame).

    Polygon: entry point of the beam to the first return, the returns in azimuth order, entry point
    of the beam to the last return, and back along the near boundary (through the corner when the
    two entry points lie on different faces). Requires b_lo > 0; face A is part of the near
    boundary when a_lo > 0 (> :data:`EPS`).
    """
    c, s = math.cos(theta), math.sin(theta)
    n = px.shape[0]
    corner = a_lo > EPS
    # entry of the first beam
    a0 = c * px[0] + s * py[0]
    b0 = -s * px[0] + c * py[0]
    t = b_lo / b0
    qa, qb = a0 * t, b_lo
    first_on_a = False
    if corner and qa < a_lo:
        t = a_lo / a0
        qa, qb = a_lo, b0 * t
        first_on_a = True
    area = 0.0
    pa, pb = qa, qb
    for k in range(n):
        a = c * px[k] + s * py[k]
        b = -s * px[k] + c * py[k]
        area += pa * b - a * pb
        pa, pb = a, b
    t = b_lo / pb
    ea, eb = pa * t, b_lo
    last_on_a = False
    if corner and ea < a_lo:
        t = a_lo / pa
        ea, eb = a_lo, pb * t
        last_on_a = True
    area += pa * eb - ea * pb
    pa, pb = ea, eb
    if last_on_a and not first_on_a:
        area += pa * b_lo - a_lo * pb
        pa, pb = a_lo, b_lo
    area += pa * qb - qa * pb
    return 0.5 * abs(area)


@njit(cache=True)
def _candidate(px: NDArray, py: NDArray, theta: float) -> tuple[float, float, float, float, float, float]:
    """(visible area, standardised θ, a_lo, a_hi, b_lo, b_hi) of orientation ``theta``."""
    a_lo, a_hi, b_lo, b_hi = _extents(px, py, theta)
    theta_s = theta + standard_turns(a_lo, a_hi, b_lo, b_hi) * HALF_PI
    # recomputed in the turned frame (not turned arithmetically) so that the area below sees
    # exactly the same coordinates: a return on the sensor's own ray must not come out at a = ±1e-17
    a_lo, a_hi, b_lo, b_hi = _extents(px, py, theta_s)
    if b_lo <= EPS:
        return math.inf, theta_s, a_lo, a_hi, b_lo, b_hi
    return visible_area(px, py, theta_s, a_lo, a_hi, b_lo), theta_s, a_lo, a_hi, b_lo, b_hi


@njit(cache=True)
def fit_rectangle(px: NDArray, py: NDArray, min_edge: float = MIN_EDGE
                  ) -> tuple[float, float, float, float, float]:
    """Standardised rectangle (θ, a_lo, a_hi, b_lo, b_hi) around returns in azimuth order (SPEC §5.2 step 6).

    Two returns give a thin edge along them. More use the orientation search of the module doc.
    Both edges are at least ``min_edge`` long; the hidden sides (a_hi, b_hi) are the ones moved.
    """
    n = px.shape[0]
    if n == 2:
        theta = math.atan2(py[1] - py[0], px[1] - px[0])
        if px[1] == px[0] and py[1] == py[0]:
            theta = math.atan2(py[0], px[0]) + HALF_PI
        _, theta_s, a_lo, a_hi, b_lo, b_hi = _candidate(px, py, theta)
    else:
        theta0 = math.atan2(py[n - 1], px[n - 1])
        step = HALF_PI / SEARCH_ANGLES
        best = math.inf
        best_theta = theta0
        theta_s, a_lo, a_hi, b_lo, b_hi = theta0, 0.0, 0.0, 0.0, 0.0
        for j in range(SEARCH_ANGLES):
            theta = theta0 + j * step
            area, ts, al, ah, bl, bh = _candidate(px, py, theta)
            if area < best or j == 0:
                best, best_theta = area, theta
                theta_s, a_lo, a_hi, b_lo, b_hi = ts, al, ah, bl, bh
        res = step
        while res > SEARCH_FINAL_RESOLUTION:
            res *= 0.5
            centre = best_theta
            for sign in (-1.0, 1.0):
                theta = centre + sign * res
                area, ts, al, ah, bl, bh = _candidate(px, py, theta)
                if area < best:
                    best, best_theta = area, theta
                    theta_s, a_lo, a_hi, b_lo, b_hi = ts, al, ah, bl, bh
    a_hi = max(a_hi, a_lo + min_edge)
    b_hi = max(b_hi, b_lo + min_edge)
    theta_s = (theta_s + math.pi) % (2.0 * math.pi) - math.pi
    return theta_s, a_lo, a_hi, b_lo, b_hi


# ----------------------------------------------------------------------------------------------
# ground hit and visibility bounds


@njit(cache=True)
def ground_hit_table(planes: NDArray, x0: float, y0: float, tile: float, sensor: NDArray, tan_elevation: float
                     ) -> NDArray:
    """``(GROUND_HIT_BEARINGS,)`` range [m] at which the ring's beam meets the ground, per bearing.

    The beam leaves the sensor (BEV ``sensor`` = (x, y, z)) with slope ``tan_elevation``; it is
    marched every 2 m from 4 m out (SPEC §5.2 step 7) until it is at or below the ground plane of
    its tile; :data:`FAR` if it leaves the grid first (upper lasers never come down).
    """
    nx, ny = planes.shape[0], planes.shape[1]
    out = np.full(GROUND_HIT_BEARINGS, FAR)
    for q in range(GROUND_HIT_BEARINGS):
        phi = GROUND_HIT_BEARING0 + q * GROUND_HIT_BEARING_STEP
        c, s = math.cos(phi), math.sin(phi)
        d = GROUND_HIT_START
        while True:
            x = sensor[0] + c * d
            y = sensor[1] + s * d
            i = math.floor((x - x0) / tile)
            j = math.floor((y - y0) / tile)
            if i < 0 or i >= nx or j < 0 or j >= ny:
                break
            p = planes[i, j]
            ground = (p[3] - p[0] * x - p[1] * y) / p[2]
            if sensor[2] + tan_elevation * d <= ground:
                out[q] = d
                break
            d += GROUND_HIT_STEP
    return out


@njit(cache=True)
def _ground_hit(table: NDArray, phi: float) -> float:
    q = int(round((phi - GROUND_HIT_BEARING0) / GROUND_HIT_BEARING_STEP))
    return table[min(max(q, 0), table.shape[0] - 1)]


@njit(cache=True)
def _test_beam(phi: float, rng: float, nx: float, ny: float, d: float, tx: float, ty: float, s_end: float,
               max_unseen: float) -> tuple[int, float]:
    """One beam against the line n·p = d extended along t: (0 continue, 1 bound at s, 2 unbounded)."""
    ux, uy = math.cos(phi), math.sin(phi)
    nu = nx * ux + ny * uy
    if nu <= 1e-9:
        return 2, 0.0  # the beam never meets the line: the side could extend unseen
    tau = d / nu
    s = tau * (tx * ux + ty * uy)
    if s - s_end > max_unseen:
        return 2, 0.0
    if s <= s_end:
        return 0, 0.0
    if rng > tau + SURFACE_TOLERANCE:
        return 1, s  # free space where the side would be
    return 0, 0.0  # occluded (or on the line)


@njit(cache=True)
def walk_bound(xy: NDArray, bearing: NDArray, dist: NDArray, start: int, direction: int, nx: float, ny: float,
               d: float, tx: float, ty: float, s_end: float, ground_hits: NDArray, max_unseen: float
               ) -> tuple[bool, float]:
    """How far the line n·p = d may extend along t beyond ``s_end``: (bounded, position s along t).

    Walks the ring's beams from index ``start`` in ``direction`` (+1 counter-clockwise, −1
    clockwise), see the module doc; the position is where the bounding beam crosses the line.
    """
    n = bearing.shape[0]
    k = start
    prev = bearing[start - direction] if 0 <= start - direction < n else 0.0
    while 0 <= k < n:
        phi = bearing[k]
        if abs(phi - prev) > MISSING_BEAM_FACTOR * AZIMUTH_STEP:
            vphi = prev + direction * AZIMUTH_STEP
            verdict, s = _test_beam(vphi, _ground_hit(ground_hits, vphi), nx, ny, d, tx, ty, s_end, max_unseen)
            if verdict == 1:
                return True, s
            if verdict == 2:
                return False, 0.0
        verdict, s = _test_beam(phi, dist[k], nx, ny, d, tx, ty, s_end, max_unseen)
        if verdict == 1:
            return True, s
        if verdict == 2:
            return False, 0.0
        prev = phi
        k += direction
    return False, 0.0


@njit(cache=True)
def extend_bound(bounded: bool, s_bound: float, s_end: float, d: float, gap: float, max_unseen: float) -> float:
    """The side's farthest position: the walk's bound plus the resolution jump, or s_end + max_unseen."""
    if not bounded:
        return s_end + max_unseen
    u = max(0.001, d - JUMP_U_SHRINK)
    jump = RESOLUTION_CORRECTION * (u * u + s_bound * s_bound) / u
    if jump > JUMP_UNBOUNDED * gap:
        return s_end + max_unseen
    if jump > JUMP_PENALTY * gap:
        jump += 2.0 * gap
    return min(max(s_bound + jump, s_end), s_end + max_unseen)


@njit(cache=True)
def bound_rectangle(theta: float, a_lo: float, a_hi: float, b_lo: float, b_hi: float, xy: NDArray,
                    bearing: NDArray, dist: NDArray, first: int, last: int, ground_hits: NDArray, gap: float,
                    max_unseen: float) -> tuple[float, NDArray]:
    """Bounds of every side of a standardised rectangle (SPEC §5.2 step 8).

    Returns the (possibly re-standardised) θ and ``(4, 2)`` [min, max] of a_lo, a_hi, b_lo, b_hi.
    Visible faces pin their side (min = max); face B's far end is bounded clockwise from the
    segment's first return; in an L view face A's far end counter-clockwise from its last return,
    otherwise face B's other end is, and the back side b_hi is unbounded.
    """
    corner = a_lo > 0
    if corner:
        width_a = math.atan2(b_hi, a_lo) - math.atan2(b_lo, a_lo)
        width_b = math.atan2(b_lo, a_lo) - math.atan2(b_lo, a_hi)
        if width_b < VISIBILITY_CUTOFF and width_b < width_a:
            # face B seen edge-on: face A is the only visible one; make it face B
            theta -= HALF_PI
            a_lo, a_hi, b_lo, b_hi = -b_hi, -b_lo, a_lo, a_hi
            corner = False
        elif width_a < VISIBILITY_CUTOFF:
            corner = False
    c, s = math.cos(theta), math.sin(theta)
    out = np.empty((4, 2))
    out[0, 0] = out[0, 1] = a_lo
    out[1, 0] = out[1, 1] = a_hi
    out[2, 0] = out[2, 1] = b_lo
    out[3, 0] = out[3, 1] = b_hi
    # a_hi: face B (line e2·p = b_lo) extending along +e1, clockwise from the first return
    ok, sb = walk_bound(xy, bearing, dist, first - 1, -1, -s, c, b_lo, c, s, a_hi, ground_hits, max_unseen)
    out[1, 1] = extend_bound(ok, sb, a_hi, b_lo, gap, max_unseen)
    if corner:
        # b_hi: face A (line e1·p = a_lo) extending along +e2, counter-clockwise from the last return
        ok, sb = walk_bound(xy, bearing, dist, last + 1, 1, c, s, a_lo, -s, c, b_hi, ground_hits, max_unseen)
        out[3, 1] = extend_bound(ok, sb, b_hi, a_lo, gap, max_unseen)
    else:
        # a_lo: face B extending along −e1, counter-clockwise; the back side is never seen
        ok, sb = walk_bound(xy, bearing, dist, last + 1, 1, -s, c, b_lo, -c, -s, -a_lo, ground_hits, max_unseen)
        out[0, 0] = -extend_bound(ok, sb, -a_lo, b_lo, gap, max_unseen)
        out[3, 1] = b_hi + max_unseen
    return theta, out


# ----------------------------------------------------------------------------------------------
# Gaussians


@njit(cache=True)
def interval_gaussian(lo_min: float, lo_max: float, hi_min: float, hi_max: float, half_min: float,
                      half_max: float, noise_var: float) -> tuple[float, float, NDArray]:
    """Mean (centre, half size) and 2×2 covariance of one axis from side intervals and a size prior.

    Each side is uniform on its interval (variance range²/12, plus ``noise_var``); centre = (lo +
    hi)/2 and half size = (hi − lo)/2 follow linearly. The mold then enters as a measurement of
    the half size: uniform on [half_min, half_max], taken as a Gaussian of the same mean and
    variance, combined by a Kalman update (the authors' ``uvBound2xyNormal``).
    """
    var_lo = (lo_max - lo_min) ** 2 / 12.0 + noise_var
    var_hi = (hi_max - hi_min) ** 2 / 12.0 + noise_var
    mean_lo = 0.5 * (lo_min + lo_max)
    mean_hi = 0.5 * (hi_min + hi_max)
    mid = 0.5 * (mean_lo + mean_hi)
    half = 0.5 * (mean_hi - mean_lo)
    p_mm = 0.25 * (var_lo + var_hi)
    p_hh = p_mm
    p_mh = 0.25 * (var_hi - var_lo)
    prior_mean = 0.5 * (half_min + half_max)
    prior_var = (half_max - half_min) ** 2 / 12.0
    gain_total = p_hh + prior_var
    k_m = p_mh / gain_total
    k_h = p_hh / gain_total
    innovation = prior_mean - half
    cov = np.empty((2, 2))
    cov[0, 0] = p_mm - k_m * p_mh
    cov[0, 1] = cov[1, 0] = p_mh - k_m * p_hh
    cov[1, 1] = p_hh - k_h * p_hh
    return mid + k_m * innovation, half + k_h * innovation, cov


@njit(cache=True)
def _box(theta: float, bounds: NDArray, along_a: bool, len_half: NDArray, wid_half: NDArray, noise_var: float,
         heading_var: float, bev: NDArray, cov: NDArray) -> None:
    """Write one box measurement (length along e1 if ``along_a``, else along e2) into ``bev``/``cov``."""
    la, lb = (len_half, wid_half) if along_a else (wid_half, len_half)
    mid_a, half_a, pa = interval_gaussian(bounds[0, 0], bounds[0, 1], bounds[1, 0], bounds[1, 1], la[0], la[1],
                                          noise_var)
    mid_b, half_b, pb = interval_gaussian(bounds[2, 0], bounds[2, 1], bounds[3, 0], bounds[3, 1], lb[0], lb[1],
                                          noise_var)
    c, s = math.cos(theta), math.sin(theta)
    bev[0] = c * mid_a - s * mid_b
    bev[1] = s * mid_a + c * mid_b
    heading = theta if along_a else theta + HALF_PI
    bev[2] = (heading + HALF_PI) % math.pi - HALF_PI  # an axis: known modulo π
    # state order (mid_a, mid_b, heading, half_length, half_width)
    local = np.zeros((5, 5))
    ia, ib = (3, 4) if along_a else (4, 3)
    bev[ia] = half_a
    bev[ib] = half_b
    local[0, 0] = pa[0, 0]
    local[0, ia] = local[ia, 0] = pa[0, 1]
    local[ia, ia] = pa[1, 1]
    local[1, 1] = pb[0, 0]
    local[1, ib] = local[ib, 1] = pb[0, 1]
    local[ib, ib] = pb[1, 1]
    local[2, 2] = heading_var
    rot = np.eye(5)
    rot[0, 0], rot[0, 1], rot[1, 0], rot[1, 1] = c, -s, s, c
    cov[:, :] = rot @ local @ rot.T


@njit(cache=True)
def measure_segments(xy: NDArray, bearing: NDArray, dist: NDArray, member: NDArray, first: NDArray, last: NDArray,
                     keep: NDArray, ground_hits: NDArray, gap: float, min_edge: float, len_half: NDArray,
                     wid_half: NDArray, min_box_length: float, fragment_min_extent: float,
                     fragment_min_separation: float, fragment_std_min: float, fragment_body_var: float,
                     heading_std: float, unobserved_var: float, max_unseen: float
                     ) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Box and fragment measurements of one ring's kept segments (SPEC §5.2 steps 6–8, "Full detection", "Fragment").

    Per kept segment: fit and bound a rectangle. A box needs the largest seen extent ≥
    ``min_box_length`` and bounds compatible with the mold (length and width half-size ranges
    ``len_half``, ``wid_half``: the longest possible extent reaches the mold's minimum and the
    seen extent does not exceed its maximum) with the long side along either axis; each compatible
    orientation gives one box. Otherwise a segment whose seen extents fit the largest car and whose
    largest seen extent exceeds ``fragment_min_extent`` is a fragment at the rectangle's centre,
    unless within ``fragment_min_separation`` of the previous fragment (SPEC §5.2, track2). Its
    position variance (both axes) is max(``fragment_std_min``², extent²/12) + ``fragment_body_var``.

    Returns ``(bev (K, 5), cov (K, 5, 5), fragment (K,), segment (K,))`` in sensor-centred
    coordinates; ``segment`` is the source segment of each row.
    """
    n_seg = first.shape[0]
    bev = np.zeros((2 * n_seg, 5))
    cov = np.zeros((2 * n_seg, 5, 5))
    frag = np.zeros(2 * n_seg, dtype=np.bool_)
    source = np.zeros(2 * n_seg, dtype=np.int64)
    noise_var = POINT_NOISE_STD * POINT_NOISE_STD
    heading_var = heading_std * heading_std
    max_len, max_wid = 2.0 * len_half[1], 2.0 * wid_half[1]
    px = np.empty(xy.shape[0])
    py = np.empty(xy.shape[0])
    k_out = 0
    last_frag_x = math.inf
    last_frag_y = math.inf
    for sidx in range(n_seg):
        if not keep[sidx]:
            continue
        m = 0
        for q in range(first[sidx], last[sidx] + 1):
            if member[q] == sidx:
                px[m] = xy[q, 0]
                py[m] = xy[q, 1]
                m += 1
        theta, a_lo, a_hi, b_lo, b_hi = fit_rectangle(px[:m], py[:m], min_edge)
        extent_a, extent_b = a_hi - a_lo, b_hi - b_lo
        theta, bounds = bound_rectangle(theta, a_lo, a_hi, b_lo, b_hi, xy, bearing, dist, first[sidx], last[sidx],
                                        ground_hits, gap, max_unseen)
        n_box = 0
        if max(extent_a, extent_b) >= min_box_length:
            max_a = bounds[1, 1] - bounds[0, 0]
            seen_a = bounds[1, 0] - bounds[0, 1]
            max_b = bounds[3, 1] - bounds[2, 0]
            seen_b = bounds[3, 0] - bounds[2, 1]
            for along_a in (True, False):
                la, lb = (len_half, wid_half) if along_a else (wid_half, len_half)
                fits = (max_a > 2.0 * la[0] and seen_a < 2.0 * la[1] and max_b > 2.0 * lb[0] and seen_b < 2.0 * lb[1])
                if fits:
                    _box(theta, bounds, along_a, len_half, wid_half, noise_var, heading_var, bev[k_out], cov[k_out])
                    source[k_out] = sidx
                    k_out += 1
                    n_box += 1
        if n_box == 0:
            fits = (extent_a < max_len and extent_b < max_wid) or (extent_a < max_wid and extent_b < max_len)
            extent = max(extent_a, extent_b)
            if fits and extent > fragment_min_extent:
                c, s = math.cos(theta), math.sin(theta)
                ca, cb = 0.5 * (a_lo + a_hi), 0.5 * (b_lo + b_hi)
                x = c * ca - s * cb
                y = s * ca + c * cb
                if math.hypot(x - last_frag_x, y - last_frag_y) < fragment_min_separation:
                    continue
                last_frag_x, last_frag_y = x, y
                var = max(fragment_std_min * fragment_std_min, extent * extent / 12.0) + fragment_body_var
                bev[k_out, 0] = x
                bev[k_out, 1] = y
                cov[k_out, 0, 0] = cov[k_out, 1, 1] = var
                cov[k_out, 2, 2] = cov[k_out, 3, 3] = cov[k_out, 4, 4] = unobserved_var
                frag[k_out] = True
                source[k_out] = sidx
                k_out += 1
    return bev[:k_out], cov[:k_out], frag[:k_out], source[:k_out]
