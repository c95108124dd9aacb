"""Rectangle fit of one ring's segments (SPEC §5.2 step 6), the first of steps 6–8.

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

The bounds of the sides are in :mod:`.bounds`, the Gaussian box measurements in :mod:`.measurement`.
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
