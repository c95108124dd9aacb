"""One numba pass over a whole sequence: DontCare test, BEV IoU and the conflict-free assignments.

Why a kernel: matching frame by frame in NumPy costs ~100 µs of call overhead per frame for a few boxes
(a paper-table grid matches ~150,000 frames). This kernel does, for every frame at once, what
:func:`framework.evaluation.prepare.match_frame` does with the same arithmetic, so the results are the
same bits:

* the DontCare test of :func:`~framework.evaluation.prepare.inside_dontcare` on the estimates that passed
  the image filter (the same clip, product and division, element by element);
* the BEV IoU of the frame's relevant (scored or ignored) ground truth with its kept estimates, by the very
  kernel :func:`framework.geometry.iou.bev_iou_matrix` calls;
* the assignment where it is forced: when no GT overlaps two estimates (IoU above the threshold), no estimate
  two GT and every overlapping pair has a positive score, every optimal assignment is exactly the set of
  overlapping pairs (see :func:`framework.evaluation.prepare.best_matches`). Other frames are flagged, and
  the caller solves them with SciPy's solver, as before.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from framework.geometry.iou import bev_iou_kernel


@njit(cache=True)
def _inside_dontcare(clipped: NDArray, area: NDArray, rows: NDArray, dontcare: NDArray, lo: int, hi: int,
                     overlap: float, keep: NDArray) -> None:
    """Clear ``keep[r]`` for each row ``r`` of ``rows`` whose clipped box lies > ``overlap`` inside one of
    ``dontcare[lo:hi]`` (the expression of ``inside_dontcare``, evaluated pair by pair)."""
    for r in rows:
        if not keep[r]:
            continue
        for d in range(lo, hi):
            ix = max(min(clipped[r, 2], dontcare[d, 2]) - max(clipped[r, 0], dontcare[d, 0]), 0.0)
            iy = max(min(clipped[r, 3], dontcare[d, 3]) - max(clipped[r, 1], dontcare[d, 1]), 0.0)
            inside = ix * iy / area[r] if area[r] > 0 else 0.0
            if inside > overlap:
                keep[r] = False
                break


@njit(cache=True)
def _forced(iou: NDArray, weights: NDArray, scores: NDArray, iou_threshold: float) -> bool:
    """Whether the assignment is forced: each row and column with at most one overlap, every overlapping
    pair with a negative cost (what ``best_matches`` tests before skipping the solver)."""
    n_rel, n_kept = iou.shape
    for i in range(n_rel):
        count = 0
        for j in range(n_kept):
            if iou[i, j] > iou_threshold:
                count += 1
                if not -scores[j] * weights[i] < 0.0:
                    return False
        if count > 1:
            return False
    for j in range(n_kept):
        count = 0
        for i in range(n_rel):
            if iou[i, j] > iou_threshold:
                count += 1
        if count > 1:
            return False
    return True


@njit(cache=True)
def _frame_sizes(gt_start: NDArray, gt_scored: NDArray, gt_ignored: NDArray, dc_box: NDArray, dc_start: NDArray,
                 est_start: NDArray, est_keep: NDArray, clipped: NDArray, clipped_area: NDArray,
                 dontcare_overlap: float) -> tuple[NDArray, NDArray, NDArray]:
    """Apply the DontCare test to ``est_keep``; each GT row's index among its frame's relevant rows (-1: not
    relevant), each frame's number of kept estimates and the offsets of the frames' IoU blocks."""
    n_frames = len(gt_start) - 1
    relevant_index = np.full(len(gt_scored), -1, np.int64)
    kept_count = np.zeros(n_frames, np.int64)
    iou_start = np.zeros(n_frames + 1, np.int64)
    for f in range(n_frames):
        e_lo, e_hi = est_start[f], est_start[f + 1]
        if dc_start[f + 1] > dc_start[f] and e_hi > e_lo:
            _inside_dontcare(clipped, clipped_area, np.arange(e_lo, e_hi), dc_box, dc_start[f], dc_start[f + 1],
                             dontcare_overlap, est_keep)
        n_rel = 0
        for g in range(gt_start[f], gt_start[f + 1]):
            if gt_scored[g] or gt_ignored[g]:
                relevant_index[g] = n_rel
                n_rel += 1
        for e in range(e_lo, e_hi):
            if est_keep[e]:
                kept_count[f] += 1
        iou_start[f + 1] = iou_start[f] + n_rel * kept_count[f]
    return relevant_index, kept_count, iou_start


@njit(cache=True)
def match_sequence_kernel(gt_bev: NDArray, gt_start: NDArray, gt_scored: NDArray, gt_ignored: NDArray,
                          dc_box: NDArray, dc_start: NDArray, est_bev: NDArray, est_start: NDArray,
                          est_keep: NDArray, est_score: NDArray, clipped: NDArray, clipped_area: NDArray,
                          dontcare_overlap: float, iou_threshold: float
                          ) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray, NDArray]:
    """Match every frame ``f`` of a sequence: GT rows ``gt_start[f]:gt_start[f+1]``, DontCare boxes
    ``dc_start[f]:…``, estimate rows ``est_start[f]:…`` (estimates sorted by frame).

    ``est_keep`` (the image filter) is updated in place with the DontCare test. Returns, per estimate,
    the matched GT row (an index into the frame's relevant GT, -1 for none) and its IoU; per frame a
    conflict flag (the caller must solve that frame) and the offset of its IoU block; the flat IoU blocks
    (relevant GT × kept estimates of each frame, row-major); and per GT row its index among the frame's
    relevant rows (-1 if not relevant).
    """
    relevant_index, kept_count, iou_start = _frame_sizes(gt_start, gt_scored, gt_ignored, dc_box, dc_start,
                                                         est_start, est_keep, clipped, clipped_area, dontcare_overlap)
    n_frames = len(gt_start) - 1
    gt_row = np.full(est_bev.shape[0], -1, np.int64)
    match_iou = np.zeros(est_bev.shape[0])
    conflict = np.zeros(n_frames, np.bool_)
    flat = np.zeros(iou_start[n_frames])
    for f in range(n_frames):
        n_kept = kept_count[f]
        if iou_start[f + 1] == iou_start[f]:
            continue
        n_rel = (iou_start[f + 1] - iou_start[f]) // n_kept
        rel, weights = np.empty((n_rel, 5)), np.empty(n_rel)
        kept, kept_rows = np.empty((n_kept, 5)), np.empty(n_kept, np.int64)
        for g in range(gt_start[f], gt_start[f + 1]):
            r = relevant_index[g]
            if r >= 0:
                rel[r] = gt_bev[g]
                weights[r] = 2.0 if gt_scored[g] else 1.0
        k = 0
        for e in range(est_start[f], est_start[f + 1]):
            if est_keep[e]:
                kept[k], kept_rows[k] = est_bev[e], e
                k += 1
        iou = bev_iou_kernel(rel, kept)
        flat[iou_start[f]:iou_start[f + 1]] = iou.ravel()
        if not _forced(iou, weights, est_score[kept_rows], iou_threshold):
            conflict[f] = True
            continue
        for i in range(n_rel):
            for j in range(n_kept):
                if iou[i, j] > iou_threshold:
                    gt_row[kept_rows[j]] = i
                    match_iou[kept_rows[j]] = iou[i, j]
    return gt_row, match_iou, conflict, iou_start, flat, relevant_index
