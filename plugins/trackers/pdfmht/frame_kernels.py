"""The tracker loop's per-frame steps fused into few numba calls (issue 17).

Why: a frame of PDFMHT does little arithmetic per call (15 objects, 4 detections on PointRCNN), so
the cost of a frame was mostly the calls themselves: each numba call from Python pays a dispatch
and per-argument unboxing, and each array it returns is boxed. The kernels here chain the existing
kernels of :mod:`.motion`, :mod:`.integrator`, :mod:`.subgrid` and :mod:`.localisation` in the
order the tracker called them, so every number is unchanged; they only remove the round trips to
Python between them. Outputs are allocated by the caller where that is cheaper than boxing.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from plugins.trackers.pdfmht import ahead as predict_ahead
from plugins.trackers.pdfmht import integrator, localisation, motion, slots, subgrid


@njit(cache=True)
def predict_frame(mean: NDArray, cov: NDArray, exist: NDArray, genuity: NDArray, detectability: NDArray,
                  rms: NDArray, stationary: NDArray, ego: NDArray, dt: float, q2dt: NDArray, damping_variance: float,
                  recycle_std: float, survival: float, false_survival: float, slope: float, inner: NDArray,
                  outer: NDArray, stationary_speed: float, min_stationary: float, a: float, d_star: float
                  ) -> tuple[NDArray, NDArray]:
    """Step 1 of SPEC §1.8: :func:`.motion.predict_slots`, :func:`.integrator.predict_kernel` (its constants
    from ``survival`` on, :attr:`.integrator.Integrator.predict_constants`) and :func:`.motion.check_slots`."""
    motion.predict_slots(mean, cov, exist, ego, dt, q2dt, damping_variance)
    integrator.predict_kernel(exist, genuity, detectability, rms, stationary, mean, survival, false_survival, slope,
                              inner, outer, stationary_speed, min_stationary, a, d_star)
    return motion.check_slots(mean, cov, exist, recycle_std)


@njit(cache=True)
def view_kernel(mean: NDArray, cov: NDArray, live: NDArray, x0: float, y0: float, tile: float, tile_visibility: NDArray,
                centre: NDArray, probs: NDArray, object_visibility: NDArray) -> None:
    """Step 3's per-object part: :func:`.subgrid.slot_subgrid` of the ``live`` slots into ``centre``/``probs``
    and :func:`.subgrid.slot_visibility` into ``object_visibility (K,)`` (zeros where not live)."""
    object_visibility[:] = 0.0
    if live.shape[0]:
        subgrid.subgrid_kernel(mean, cov, live, x0, y0, tile, centre, probs)
        subgrid.visibility_kernel(centre, probs, tile_visibility, live, object_visibility)


@njit(cache=True)
def report_kernel(label: NDArray, mean: NDArray, cov: NDArray, exist: NDArray, genuity: NDArray, rows: NDArray,
                  next_label: int, ids: NDArray, bev: NDArray, score: NDArray, exponents: NDArray, along: float,
                  across: float, nodes: NDArray) -> int:
    """Step 7's first half: :func:`.slots.report_rows_kernel` (labels, boxes, r·g of ``rows``; returns the next
    label) and, when ``exponents`` has a row per reported object, :func:`.localisation.match_exponents` into it."""
    next_label = slots.report_rows_kernel(label, mean, exist, genuity, rows, next_label, ids, bev, score)
    if exponents.shape[0] == rows.shape[0] and rows.shape[0] > 0:
        localisation.match_exponents(mean[:, 2], cov, rows, along, across, nodes, exponents)
    return next_label


@njit(cache=True)
def finish_report(expm1: NDArray, score: NDArray, mean: NDArray, cov: NDArray, rows: NDArray, future_ego: NDArray,
                  heading_scale: float, dt: float, q2dt: NDArray, damping_variance: float, ahead: NDArray) -> None:
    """Step 7's second half: ``score`` × :func:`.localisation.disc_from_expm1` of ``expm1`` (of the exponents, when
    it has a row per object), and, when ``ahead`` has a row per object, the boxes of
    :func:`.motion.predict_rows_ahead` into it (:func:`.ahead.boxes_ahead`, the same bits)."""
    n = rows.shape[0]
    if expm1.shape[0] == n and n > 0:
        inside = np.empty(n)
        localisation.disc_from_expm1(expm1, inside)
        for i in range(n):
            score[i] = score[i] * inside[i]
    if ahead.shape[0] == n and n > 0:
        predict_ahead.boxes_ahead(mean, cov, rows, future_ego, heading_scale, dt, q2dt, damping_variance, ahead)
