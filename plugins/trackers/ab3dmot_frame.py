"""One AB3DMOT frame in two numba calls, :func:`frame_start` and :func:`frame_finish`, around the assignment.

Why: with a handful of tracks per frame, a frame's cost was the Python and dispatch overhead of a dozen
small kernels and NumPy calls (each numba call costs about a microsecond before any arithmetic). These
two kernels run the steps of :mod:`.ab3dmot_kernels` back to back, so a frame crosses into compiled
code twice. What stays in Python between them: the affinity (:mod:`framework.geometry.iou`'s public functions,
which check their inputs; IoU and GIoU are the framework's), SciPy's Hungarian solver and NumPy's
``arctan2`` (its SIMD version rounds differently from the C library's): what has no bit-identical
numba counterpart or is not this plugin's to call from a kernel.

The steps, their order and their floating-point operations are those of the module docstring of
:mod:`.ab3dmot`; tests/trackers/test_ab3dmot_frame.py pins the two kernels against the step-by-step
kernels and NumPy, bit for bit.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numpy.typing import NDArray

from plugins.trackers.ab3dmot_kernels import (
    ahead_boxes,
    birth_report_delete,
    box_columns,
    compensate_ego,
    measurement_rows,
    predict,
    update,
)
from plugins.trackers.ego_boxes import compose_motion, positive_scores
from plugins.trackers.numpy_gesv import inv

# Kalman filter constants (SPEC §3.1; identical in the 2022 class KF, SPEC §3.2).
_P0 = np.diag(np.array([10.0] * 7 + [10000.0] * 3))   # filterpy I10, velocity ×1000, then all ×10
_Q = np.diag(np.array([1.0] * 7 + [0.01] * 3))        # filterpy I10, velocity ×0.01
# F = I10 with ones at (i, i + 7) (dt = 1 frame), H = [I7 0] and R = I7 are applied inside the kernels.


@nb.njit(cache=True)
def centre_affinity(det_bev: NDArray, det_z: NDArray, trk_bev: NDArray, trk_z: NDArray) -> NDArray:
    """``(N_det, K)`` minus the 3-D distance of the box centres (metric ``dist_3d``).

    ``-np.linalg.norm`` of the centre difference: the squares summed in x, y, z order, then the root.
    """
    n, k = det_bev.shape[0], trk_bev.shape[0]
    out = np.empty((n, k))
    for i in range(n):
        for j in range(k):
            dx = det_bev[i, 0] - trk_bev[j, 0]
            dy = det_bev[i, 1] - trk_bev[j, 1]
            dz = det_z[i] - trk_z[j]
            out[i, j] = -math.sqrt(dx * dx + dy * dy + dz * dz)
    return out


@nb.njit(cache=True)
def frame_start(x: NDArray, P: NDArray, counts: NDArray, n: int, bev: NDArray, z_centre: NDArray,
                half_height: NDArray, z: NDArray, ego_from_previous: NDArray, compensate: bool, future_ego: NDArray,
                horizon: int, motion: NDArray) -> tuple:
    """Steps 1-3 up to the affinity, in place on the first ``n`` tracks of the state buffers.

    Predicts, (2022) moves the positions by the ego step, writes the detections' measurement rows
    into the first rows of the buffer ``z`` and the motion into frame ``k + horizon`` into ``motion``
    (:func:`.ego_boxes.compose_motion`; its yaw is NumPy's ``arctan2``, taken in Python). Returns the
    box columns ``(bev, z, half_height)`` of the detections, then of the predicted tracks (centre
    heights, half sizes: what the affinity compares, :func:`.ab3dmot_kernels.box_columns`), and
    whether the motion is known.
    """
    predict(x[:n], P[:n], _Q, counts[:n, 2], counts[:n, 3])
    if compensate:
        compensate_ego(x[:n], ego_from_previous)
    rows = z[:bev.shape[0]]
    rows[:] = measurement_rows(bev, z_centre, half_height)
    known, composed = compose_motion(future_ego, horizon)
    motion[:] = composed
    det_bev, det_z, det_hh = box_columns(rows)
    trk_bev, trk_z, trk_hh = box_columns(x[:n])
    return det_bev, det_z, det_hh, trk_bev, trk_z, trk_hh, known


@nb.njit(cache=True)
def frame_finish(x: NDArray, P: NDArray, counts: NDArray, raw: NDArray, n: int, z: NDArray, z_raw: NDArray,
                 affinity: NDArray, rows: NDArray, cols: NDArray, threshold: float, next_id: int, report_all: bool,
                 min_hits: int, max_age: int, ego_relative: bool, ego_from_previous: NDArray, horizon: int,
                 known: bool, motion: NDArray, yaw: float) -> tuple:
    """Steps 3-7 after the assignment ``(rows, cols)`` on the ``affinity``, and the output arrays.

    In place on the state buffers (first ``n`` rows the tracks, room for ``len(z_raw)`` more) and
    with the measurement rows ``z[:len(z_raw)]``: pairs with affinity below ``threshold`` rejected;
    the matched tracks updated (counters: no miss, one more hit, the raw score); births, deletion
    and report (:func:`.ab3dmot_kernels.birth_report_delete`). Returns ``(ids, bev, z, half_height,
    score)`` of the reported tracks (output ids, logistic scores), the centres and heights of their
    boxes ``horizon`` frames ahead (``(bev, z)``, empty unless ``known``; the half heights are the
    same; ``ego_relative``: the velocity is relative to the ego car, 2019), then the number of tracks
    and the next internal id.
    """
    n_det = z_raw.shape[0]
    z = z[:n_det]
    det = np.empty(rows.shape[0], np.int64)
    trk = np.empty(rows.shape[0], np.int64)
    n_matched = 0
    for p in range(rows.shape[0]):
        if affinity[rows[p], cols[p]] >= threshold:
            det[n_matched], trk[n_matched] = rows[p], cols[p]
            n_matched += 1
    det, trk = det[:n_matched], trk[:n_matched]
    update(x, P, trk, z, det)
    for m in range(n_matched):
        k = trk[m]
        counts[k, 3] = 0
        counts[k, 1] += 1
        counts[k, 2] += 1
        raw[k] = z_raw[det[m]]
    n, reported = birth_report_delete(x, P, counts, raw, n, z, z_raw, det, next_id, _P0, report_all, min_hits,
                                      max_age)
    next_id += n_det - n_matched                        # one new track per unmatched detection
    x_rep = x[reported]
    bev, z_centre, half_height = box_columns(x_rep)
    if known:
        back = inv(ego_from_previous) if ego_relative else np.eye(4)
        a_bev, a_z, _ = ahead_boxes(x_rep, horizon, back, ego_relative, motion, yaw)
    else:
        a_bev, a_z = np.zeros((0, 5)), np.zeros(0)
    ids = counts[reported, 0] + 1
    return ids, bev, z_centre, half_height, positive_scores(raw[reported]), a_bev, a_z, n, next_id
