"""KITTI-style bird's-eye-view average precision of car detections (the paper's Table I metric).

Why our own: the detector table compares VoxelJones models on frames the official devkit cannot
read (simulated sweeps, six real frames with BEV-only detections), so the devkit's rules are
reimplemented on BEV boxes:

* difficulty levels (cumulative: easy ⊂ moderate ⊂ hard):
  easy = truncation ≤ 0.15, occlusion ≤ 0, image box height ≥ 40 px;
  moderate = 0.3, 1, 25 px; hard = 0.5, 2, 25 px;
* a ground-truth box outside the level, or flagged ``ignore`` (e.g. a Van, the devkit's
  neighbouring class of Car, or a car outside the detector's view), is "don't care": a detection
  matched to it is neither a true nor a false positive, and missing it is no false negative;
* matching at BEV IoU ≥ 0.7 (:func:`framework.geometry.iou.bev_iou_matrix`), greedily by
  descending score: each detection takes the unmatched counted box of highest IoU, else an
  unmatched don't-care box, else it is a false positive;
* **40-point interpolated AP** (the devkit's "R40" since August 2019; the 2019 paper's era used
  11 points, available with ``n_points=11``): the mean over recall positions r = 1/40 … 1 of the
  highest precision at any recall ≥ r along the score-ranked list. The devkit discretises the
  ranked list at 41 score thresholds first; on the same matches the two differ only by that
  discretisation.

Detections are not filtered by image height here (the devkit drops detections under the level's
minimum height); callers with image boxes can drop them before.

Why in :mod:`framework.evaluation`: it is an evaluation metric, not part of a detector. The
VoxelJones tables use it, and so does the lidar check (:mod:`framework.lidar.tracking_check`),
which may not import a plugin (``tests/framework/test_layering.py``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from framework.geometry.iou import bev_iou_matrix
from framework.ground_truth import CAR, VAN, GroundTruth

#: Level name → (max truncation, max occlusion, min image box height [px]).
LEVELS: dict[str, tuple[float, int, float]] = {"easy": (0.15, 0, 40.0), "moderate": (0.3, 1, 25.0),
                                               "hard": (0.5, 2, 25.0)}
IOU_THRESHOLD = 0.7

#: One frame: (gt boxes (N, 5), gt level mask (N, 3), gt ignore (N,), det boxes (M, 5), det scores (M,)).
APFrame = tuple[ArrayLike, ArrayLike, ArrayLike, ArrayLike, ArrayLike]


def difficulty_masks(truncated: ArrayLike, occluded: ArrayLike, box_height: ArrayLike) -> NDArray[np.bool_]:
    """``(N, 3)`` bool: does each box count at the easy, moderate and hard level (KITTI rules)."""
    tr = np.asarray(truncated, dtype=np.float64).reshape(-1)
    oc = np.asarray(occluded, dtype=np.float64).reshape(-1)
    h = np.asarray(box_height, dtype=np.float64).reshape(-1)
    if not len(tr) == len(oc) == len(h):
        raise ValueError(f"truncated, occluded and box_height must have equal lengths, got "
                         f"{len(tr)}, {len(oc)}, {len(h)}")
    return np.column_stack([(tr <= t) & (oc <= o) & (h >= m) for t, o, m in LEVELS.values()]).reshape(-1, 3)


def frame_from_labels(gt: GroundTruth, det_boxes: ArrayLike, det_scores: ArrayLike,
                      view: tuple[float, float, float] | None = None) -> APFrame:
    """The :data:`APFrame` of one labelled frame: Cars are counted, Vans are don't care.

    Parameters
    ----------
    gt
        The frame's labels (any categories; only Car and Van are used).
    det_boxes, det_scores
        ``(M, 5)`` BEV detections and their scores.
    view
        Optional ``(x_min, x_max, |y|_max)``: cars outside are don't care and detections outside
        are dropped (a detector that never looks there should not be charged for it).
    """
    keep = (gt.category == CAR) | (gt.category == VAN)
    boxes = gt.boxes.bev[keep]
    levels = difficulty_masks(gt.truncated[keep], gt.occluded[keep], (gt.bbox2d[:, 3] - gt.bbox2d[:, 1])[keep])
    ignore = gt.category[keep] == VAN
    det = _boxes(det_boxes, "det_boxes")
    scores = _scores(det_scores, len(det))
    if view is not None:
        x0, x1, ymax = view
        ignore = ignore | ~((boxes[:, 0] >= x0) & (boxes[:, 0] <= x1) & (np.abs(boxes[:, 1]) <= ymax))
        inside = (det[:, 0] >= x0) & (det[:, 0] <= x1) & (np.abs(det[:, 1]) <= ymax)
        det, scores = det[inside], scores[inside]
    return boxes, levels, ignore, det, scores


def _boxes(boxes: ArrayLike, name: str) -> NDArray[np.float64]:
    arr = np.asarray(boxes, dtype=np.float64)
    if arr.size == 0:
        return np.zeros((0, 5))
    if arr.ndim != 2 or arr.shape[1] != 5:
        raise ValueError(f"{name} must have shape (N, 5) (x, y, heading, half_length, half_width), "
                         f"got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} contains NaN or infinity")
    return arr


def _scores(scores: ArrayLike, n: int) -> NDArray[np.float64]:
    arr = np.asarray(scores, dtype=np.float64).reshape(-1)
    if len(arr) != n:
        raise ValueError(f"det_scores has {len(arr)} values for {n} detection boxes")
    if not np.isfinite(arr).all():
        raise ValueError("det_scores contains NaN or infinity")
    return arr


def match_frame(gt_boxes: NDArray, counted: NDArray[np.bool_], det_boxes: NDArray, det_scores: NDArray,
                iou_threshold: float = IOU_THRESHOLD) -> NDArray[np.int8]:
    """``(M,)`` per detection: 1 = true positive, 0 = false positive, −1 = matched a don't-care box.

    Greedy in descending score (ties keep input order); a detection prefers an unmatched counted
    box (highest IoU ≥ threshold), then an unmatched don't-care box.
    """
    out = np.zeros(len(det_boxes), dtype=np.int8)
    if len(det_boxes) == 0 or len(gt_boxes) == 0:
        return out
    iou = bev_iou_matrix(det_boxes, gt_boxes)
    taken = np.zeros(len(gt_boxes), dtype=bool)
    for d in np.argsort(-det_scores, kind="stable"):
        ok = (iou[d] >= iou_threshold) & ~taken
        for group, value in ((ok & counted, 1), (ok & ~counted, -1)):
            if group.any():
                g = int(np.argmax(np.where(group, iou[d], -1.0)))
                taken[g] = True
                out[d] = value
                break
    return out


def interpolated_ap(tp: NDArray[np.bool_], scores: NDArray, n_gt: int, n_points: int = 40) -> float:
    """Interpolated AP of ranked detections (``tp`` flags, their ``scores``) against ``n_gt`` boxes.

    ``n_points`` = 40: recall positions 1/40 … 1; 11: 0, 0.1 … 1. NaN when ``n_gt`` is 0.
    """
    if n_gt == 0:
        return float("nan")
    if n_points == 40:
        positions = np.arange(1, 41) / 40.0
    elif n_points == 11:
        positions = np.linspace(0.0, 1.0, 11)
    else:
        raise ValueError(f"n_points must be 40 (KITTI R40) or 11 (KITTI R11), got {n_points}")
    if len(tp) == 0:
        return 0.0
    order = np.argsort(-np.asarray(scores), kind="stable")
    hits = np.asarray(tp, dtype=bool)[order]
    ctp = np.cumsum(hits)
    recall = ctp / n_gt
    precision = ctp / np.arange(1, len(hits) + 1)
    # best precision at recall >= r: a running maximum from the end of the list
    best = np.maximum.accumulate(precision[::-1])[::-1]
    idx = np.searchsorted(recall, positions - 1e-12, side="left")
    values = np.where(idx < len(best), best[np.minimum(idx, len(best) - 1)], 0.0)
    return float(values.mean())


def bev_average_precision(frames: Sequence[APFrame], iou_threshold: float = IOU_THRESHOLD, n_points: int = 40
                          ) -> dict:
    """KITTI BEV AP at easy, moderate and hard over ``frames`` (see the module docstring).

    Parameters
    ----------
    frames
        Per frame ``(gt_boxes (N, 5), gt_levels (N, 3) bool, gt_ignore (N,) bool, det_boxes (M, 5),
        det_scores (M,))``; ``gt_levels[:, k]`` says whether a box counts at level k (easy,
        moderate, hard; :func:`difficulty_masks`), ``gt_ignore`` marks boxes that are don't care
        at every level.
    iou_threshold
        Minimum BEV IoU of a match (0.7 for cars).
    n_points
        40 (R40, default) or 11 (R11).

    Returns
    -------
    dict
        ``easy``, ``moderate``, ``hard`` (AP in [0, 1], NaN without counted boxes), ``n_gt``
        (counted boxes per level), ``n_detections``, ``iou_threshold``, ``n_points``.

    Raises
    ------
    ValueError
        A frame that is not a 5-tuple, or arrays of inconsistent shapes or with NaN.
    """
    parsed = []
    for k, frame in enumerate(frames):
        if not isinstance(frame, Sequence) or len(frame) != 5:
            raise ValueError(f"AP frame {k}: expected (gt_boxes, gt_levels, gt_ignore, det_boxes, det_scores)")
        gt = _boxes(frame[0], f"frame {k} gt_boxes")
        levels = np.asarray(frame[1], dtype=bool).reshape(-1, 3) if len(gt) else np.zeros((0, 3), dtype=bool)
        ignore = np.asarray(frame[2], dtype=bool).reshape(-1) if len(gt) else np.zeros(0, dtype=bool)
        if len(levels) != len(gt) or len(ignore) != len(gt):
            raise ValueError(f"AP frame {k}: {len(gt)} gt boxes but {len(levels)} level rows and "
                             f"{len(ignore)} ignore flags")
        det = _boxes(frame[3], f"frame {k} det_boxes")
        parsed.append((gt, levels, ignore, det, _scores(frame[4], len(det))))
    out: dict = {"n_gt": {}, "n_detections": sum(len(p[3]) for p in parsed), "iou_threshold": iou_threshold,
                 "n_points": n_points}
    for level, name in enumerate(LEVELS):
        tps, scores, n_gt = [], [], 0
        for gt, levels, ignore, det, det_scores in parsed:
            counted = levels[:, level] & ~ignore
            n_gt += int(counted.sum())
            result = match_frame(gt, counted, det, det_scores, iou_threshold)
            kept = result >= 0
            tps.append(result[kept] == 1)
            scores.append(det_scores[kept])
        tp = np.concatenate(tps) if tps else np.zeros(0, dtype=bool)
        sc = np.concatenate(scores) if scores else np.zeros(0)
        out[name] = interpolated_ap(tp, sc, n_gt, n_points)
        out["n_gt"][name] = n_gt
    return out
