"""Gaussian box and fragment measurements of one ring's segments (SPEC §5.2 "Full detection", "Fragment").

Why Gaussians: each side's interval [seen, bound] (:mod:`.bounds`) is taken as uniform, and a
uniform becomes a Gaussian of the same mean and variance; a soft car-size prior (the "mold") then
turns a partly seen car into a full box measurement. Segments that cannot give a box but are
car-sized become position-only fragments.

Decision where SPEC §5.2 is silent:

* **Noise floor**: every side's interval variance gets :data:`POINT_NOISE_STD`² added (range noise
  and fit error), so that pinned sides still give a positive-definite covariance; the heading gets
  a fixed standard deviation (the bounds say nothing about it; the code set its variance to 0).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from plugins.detectors.sparse_lidar.bounds import bound_rectangle
from plugins.detectors.sparse_lidar.rectangle import HALF_PI, fit_rectangle

#: Range noise + fit error added to every side's interval [m] (ours).
POINT_NOISE_STD = 0.05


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
