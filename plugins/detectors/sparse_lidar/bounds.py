"""Visibility bounds of a fitted rectangle's sides from the ring's own beams (SPEC §5.2 steps 7–8).

Why bounds: a rectangle around the returns is only a lower bound on the car (:mod:`.rectangle` has the
frame and the standardised rectangle); how far each unseen side can extend follows from what the same
laser saw next to the segment.

Decisions where SPEC §5.2 is silent (each a named constant below):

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
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from plugins.detectors.sparse_lidar.rectangle import HALF_PI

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
