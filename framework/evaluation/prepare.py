"""Ground-truth scoring, estimate filtering and per-frame matching, computed once (SPEC §2.2–2.4).

This is the "dataset" half of the evaluation (TrackEval's split, DESIGN §1.2): it turns labels and
an estimate table into per-frame match records. Every metric — the paper's curves, MOTA/MOTP,
CLEAR, HOTA, IDF1 — is computed from these records, so the filtering and the matching are
defined in exactly one place.

Policy, every item a documented config value of :class:`EvalParams`:

* **Scored ground truth**: class Car passing KITTI's "hard" difficulty (truncation ≤ 0.5,
  occlusion ≤ 2, image-box height ≥ 25 px). **Ignored**: Vans and harder Cars — a match to them
  is neither a true nor a false positive. Other classes are not ground truth at all. With the
  paper's scenes this gives 8307 scored annotations of 281 vehicles, the paper's counts.
* **Estimates dropped before scoring**: outside the camera wedge |y| > 0.9·x + 3; or whose 3-D
  box (1.7 m high on flat ground 1.65 m below the camera — we have no lidar ground planes) is
  more than 40 % outside the image or less than 22 px high once clipped; or whose clipped image
  box lies more than 60 % inside a DontCare region.
* **Matching**: BEV IoU (exact rotated rectangles). Pairs with IoU > ``iou_threshold`` may match;
  the Hungarian method maximises the summed estimate score, doubled for scored GT, over those
  pairs. It runs once with all estimates, not per threshold (as the authors' evaluator).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from framework.assignment import linear_sum_assignment
from framework.estimates import EstimateTable
from framework.geometry.bev import project_to_image
from framework.geometry.iou import bev_iou_matrix
from framework.ground_truth import CAR, DONTCARE, VAN, GroundTruth
from framework.types import Boxes, Calibration
from framework.validation import param, validate_params


@dataclass(frozen=True)
class EvalParams:
    """Evaluation policy (``conf/eval/paper.yaml``); defaults are the paper's (SPEC §2)."""

    iou_threshold: float = param(0.3, gt=0, le=1)  #: "ok" match, paper panels 1 and 3 and MOTA
    close_fit_iou: float = param(0.7, gt=0, le=1)  #: "good" match, panel 2 (KITTI detection benchmark's car IoU)
    prediction_iou: float = param(0.1, gt=0, le=1)  #: panel 4 (paper text; the authors' code hard-codes 0.3)
    prediction_frames: int = param(10, ge=1, le=1000)  #: 1 s at 10 Hz
    max_truncation: float = param(0.5, ge=0, le=1)  #: KITTI "hard"
    max_occlusion: int = param(2, ge=0, le=3)  #: KITTI "hard"
    min_height_px: float = param(25.0, ge=0)  #: KITTI "hard"
    fov_slope: float = param(0.9, ge=0)  #: drop estimates with |y| > slope·x + offset
    fov_offset: float = param(3.0)
    max_image_truncation: float = param(0.4, ge=0, le=1)  #: drop estimates more than 40 % outside the image
    min_estimate_height_px: float = param(22.0, ge=0)
    dontcare_overlap: float = param(0.6, ge=0, le=1)  #: fraction of the estimate's image box inside a DontCare box
    camera_height: float = param(1.65, gt=0)  #: flat ground below the camera (no lidar ground planes here)
    box_height: float = param(1.7, gt=0)  #: height of the evaluation box (SPEC §2.3)
    #: only Car is scored: matching, difficulty and the paper's counts are defined for cars
    scored_classes: tuple[str, ...] = param(("Car",), choices=("Car",), min_length=1)

    def __post_init__(self) -> None:
        # A frozen dataclass built from the config (framework.config) or a run's metrics.json: an impossible
        # threshold or horizon stops here, before any scene is loaded.
        validate_params(self, "eval")


def scored_and_ignored(gt: GroundTruth, params: EvalParams) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Masks of scored and ignored ground truth of one frame (SPEC §2.2)."""
    height = gt.bbox2d[:, 3] - gt.bbox2d[:, 1]
    car = gt.category == CAR
    easy_enough = (gt.truncated <= params.max_truncation) & (gt.occluded <= params.max_occlusion) & (
        height >= params.min_height_px)
    scored = car & easy_enough
    ignored = (car & ~easy_enough) | (gt.category == VAN)
    return scored, ignored


def keep_estimates(boxes: Boxes, dontcare_boxes: NDArray, calibration: Calibration,
                   params: EvalParams) -> NDArray[np.bool_]:
    """Mask of estimates that survive the field-of-view, image and DontCare filters (SPEC §2.3)."""
    if len(boxes.bev) == 0:
        return np.zeros(0, bool)
    keep, clipped, clipped_area = image_filter(boxes.bev, calibration, params)
    if len(dontcare_boxes) and np.any(keep):
        keep &= ~inside_dontcare(clipped, clipped_area, dontcare_boxes, params.dontcare_overlap)
    return keep


def image_filter(bev: NDArray, calibration: Calibration,
                 params: EvalParams) -> tuple[NDArray[np.bool_], NDArray, NDArray]:
    """The field-of-view and image filters of ``(N, 5)`` BEV boxes, with their clipped image boxes and areas.

    Every step is row by row, so a whole sequence's estimates can be filtered in one call (what
    :func:`match_sequence` does: one call per sequence instead of one per frame) with the same bits
    as frame by frame; only the DontCare test (:func:`inside_dontcare`) needs the frame.
    """
    keep = np.abs(bev[:, 1]) <= params.fov_slope * bev[:, 0] + params.fov_offset
    bbox, in_front = project_to_image(Boxes.trusted(bev), calibration.P2, params.box_height, params.camera_height)
    keep &= in_front
    width, height = calibration.image_size
    full = np.nan_to_num(bbox)
    clipped = np.column_stack([np.clip(full[:, 0], 0, width), np.clip(full[:, 1], 0, height),
                               np.clip(full[:, 2], 0, width), np.clip(full[:, 3], 0, height)])
    full_area = (full[:, 2] - full[:, 0]) * (full[:, 3] - full[:, 1])
    clipped_area = np.maximum(clipped[:, 2] - clipped[:, 0], 0) * np.maximum(clipped[:, 3] - clipped[:, 1], 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        truncation = np.where(full_area > 0, 1 - clipped_area / full_area, 1.0)
    keep &= truncation <= params.max_image_truncation
    keep &= (clipped[:, 3] - clipped[:, 1]) >= params.min_estimate_height_px
    return keep, clipped, clipped_area


def inside_dontcare(clipped: NDArray, clipped_area: NDArray, dontcare_boxes: NDArray,
                    overlap: float) -> NDArray[np.bool_]:
    """Mask of clipped image boxes more than ``overlap`` of whose area lies inside one DontCare box of the frame."""
    ix = np.clip(np.minimum(clipped[:, None, 2], dontcare_boxes[None, :, 2])
                 - np.maximum(clipped[:, None, 0], dontcare_boxes[None, :, 0]), 0, None)
    iy = np.clip(np.minimum(clipped[:, None, 3], dontcare_boxes[None, :, 3])
                 - np.maximum(clipped[:, None, 1], dontcare_boxes[None, :, 1]), 0, None)
    with np.errstate(divide="ignore", invalid="ignore"):
        inside = np.where(clipped_area[:, None] > 0, ix * iy / clipped_area[:, None], 0.0)
    return np.any(inside > overlap, axis=1)


@dataclass(frozen=True, slots=True)
class FrameMatches:
    """Match records of one frame, over the estimates that survived filtering.

    Attributes
    ----------
    frame : frame index
    est_track_id, est_score : ``(E,)`` the kept estimates
    est_gt_row : ``(E,)`` row of the matched ground truth in ``gt_track_id`` or -1
    est_iou : ``(E,)`` IoU with the matched GT (0 if none)
    est_is_tp : ``(E,)`` matched to a scored GT
    est_is_ignored : ``(E,)`` matched to an ignored GT (discarded from every count)
    gt_track_id : ``(G,)`` ids of the scored GT of this frame
    iou_scored : ``(G, E)`` BEV IoU between scored GT and kept estimates (for CLEAR/HOTA/IDF1)
    """

    frame: int
    est_track_id: NDArray[np.int64]
    est_score: NDArray[np.float64]
    est_gt_row: NDArray[np.int64]
    est_iou: NDArray[np.float64]
    est_is_tp: NDArray[np.bool_]
    est_is_ignored: NDArray[np.bool_]
    gt_track_id: NDArray[np.int64]
    iou_scored: NDArray[np.float64]

    @property
    def n_missed(self) -> int:
        """Scored GT without a true-positive match."""
        return len(self.gt_track_id) - int(self.est_is_tp.sum())


def match_frame(gt: GroundTruth, est_boxes: Boxes, est_ids: NDArray, est_scores: NDArray,
                calibration: Calibration, params: EvalParams, iou_threshold: float,
                keep: NDArray[np.bool_] | None = None) -> FrameMatches:
    """Filter one frame's estimates and match them to ground truth (SPEC §2.4 steps 1–2).

    ``keep``: the filter's mask when the caller computed it already (:func:`match_sequence`, for a whole
    sequence at once); by default :func:`keep_estimates`.
    """
    scored, ignored = scored_and_ignored(gt, params)
    if keep is None:
        keep = keep_estimates(est_boxes, gt.bbox2d[gt.category == DONTCARE], calibration, params)
    bev = est_boxes.bev[keep]
    ids, scores = np.asarray(est_ids)[keep], np.asarray(est_scores)[keep]
    relevant = np.flatnonzero(scored | ignored)
    iou = bev_iou_matrix(gt.boxes.bev[relevant], bev)
    ok = iou > iou_threshold
    weight = np.where(scored[relevant], 2.0, 1.0)
    cost = np.where(ok, -scores[None, :] * weight[:, None], 0.0)
    gt_row = np.full(len(ids), -1, np.int64)
    match_iou = np.zeros(len(ids))
    if ok.any():
        rows, cols = best_matches(ok, cost)
        gt_row[cols] = rows
        match_iou[cols] = iou[rows, cols]
    matched = gt_row >= 0
    is_scored = np.zeros(len(ids), bool)
    is_scored[matched] = scored[relevant][gt_row[matched]]
    # Re-index the matched rows into the scored-only GT list used by the identity metrics.
    scored_positions = np.cumsum(scored[relevant]) - 1
    est_gt_row = np.full(len(ids), -1, np.int64)
    est_gt_row[is_scored] = scored_positions[gt_row[is_scored]]
    return FrameMatches(
        frame=gt.frame,
        est_track_id=ids.astype(np.int64),
        est_score=scores.astype(np.float64),
        est_gt_row=est_gt_row.astype(np.int64),
        est_iou=match_iou,
        est_is_tp=is_scored,
        est_is_ignored=matched & ~is_scored,
        gt_track_id=gt.track_id[scored],
        iou_scored=iou[scored[relevant]],
    )


def best_matches(ok: NDArray[np.bool_], cost: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
    """The (GT row, estimate) pairs of the minimum-cost assignment that pass the IoU test ``ok``.

    Most frames have no conflict: each GT overlaps at most one estimate and each estimate at most one
    GT. Then every allowed pair has a strictly negative cost and the pairs form a matching, so every
    optimal assignment contains all of them and nothing else that passes ``ok``: the allowed pairs *are*
    the answer :func:`scipy.optimize.linear_sum_assignment` would give, without calling it. Any conflict
    (or a zero cost, i.e. a zero score) goes to the solver.
    """
    if ok.sum(axis=0).max() <= 1 and ok.sum(axis=1).max() <= 1 and np.all(cost[ok] < 0.0):
        return np.nonzero(ok)
    rows, cols = linear_sum_assignment(cost)
    good = ok[rows, cols]
    return rows[good], cols[good]


def match_sequence(labels: dict[int, GroundTruth], table: EstimateTable, frames: NDArray, calibration: Calibration,
                   params: EvalParams, iou_threshold: float) -> list[FrameMatches]:
    """:func:`match_frame` for every frame in ``frames`` (missing label frames count as empty), in one pass.

    The image filter runs once over the whole table (:func:`image_filter` is row by row, so the masks are
    those of :func:`keep_estimates` frame by frame); the DontCare test, the IoU and the forced assignments of
    every frame run in one kernel (:func:`framework.evaluation.match_kernel.match_sequence_kernel`, the same
    arithmetic as :func:`match_frame`); only frames with a real choice go to the solver (:func:`best_matches`).
    The records are those of :func:`match_frame`, bit for bit (``tests/evaluation/test_sequence_matching.py``).
    """
    from framework.evaluation.match_kernel import match_sequence_kernel

    frames = np.asarray(frames, np.int64)
    gt = _flat_ground_truth(labels, frames)
    scored, ignored = scored_and_ignored(gt.truth, params)
    dontcare = gt.truth.category == DONTCARE
    dc_start = _offsets(dontcare, gt.start)
    est = _frame_sorted_estimates(table, frames)
    keep = np.zeros(0, bool)
    clipped, clipped_area = np.zeros((0, 4)), np.zeros(0)
    if est.n:
        keep, clipped, clipped_area = image_filter(est.bev, calibration, params)
    gt_row, match_iou, conflict, iou_start, flat_iou, relevant_index = match_sequence_kernel(
        gt.truth.boxes.bev, gt.start, scored, ignored, np.ascontiguousarray(gt.truth.bbox2d[dontcare]),
        dc_start, est.bev, est.start, keep, est.score, clipped, clipped_area,
        float(params.dontcare_overlap), float(iou_threshold))
    relevant = relevant_index >= 0
    rel_scored = scored[relevant]  # per relevant GT row, frame by frame
    rel_start = _offsets(relevant, gt.start)
    for f in np.flatnonzero(conflict):  # a real choice: the solver, as match_frame
        e = est.start[f] + np.flatnonzero(keep[est.start[f]:est.start[f + 1]])
        iou = flat_iou[iou_start[f]:iou_start[f + 1]].reshape(-1, len(e))
        weight = np.where(rel_scored[rel_start[f]:rel_start[f + 1]], 2.0, 1.0)
        ok = iou > iou_threshold
        rows, cols = best_matches(ok, np.where(ok, -est.score[e][None, :] * weight[:, None], 0.0))
        gt_row[e[cols]] = rows
        match_iou[e[cols]] = iou[rows, cols]
    return _frame_records(frames, gt, scored, rel_scored, rel_start, est, keep, gt_row, match_iou, iou_start,
                          flat_iou)


@dataclass(frozen=True)
class _FlatTruth:
    truth: GroundTruth  #: every frame's rows, frame by frame (file order within a frame)
    start: NDArray[np.int64]  #: rows of frame k: start[k]:start[k + 1]


def _flat_ground_truth(labels: dict[int, GroundTruth], frames: NDArray[np.int64]) -> _FlatTruth:
    parts = [labels.get(int(f)) for f in frames.tolist()]
    parts = [p for p in parts if p is not None and len(p)]
    counts = np.array([len(labels[int(f)]) if int(f) in labels else 0 for f in frames.tolist()], np.int64)
    start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    if not parts:
        return _FlatTruth(empty_ground_truth(-1), start)
    cat = np.concatenate
    truth = GroundTruth.trusted(-1, cat([p.track_id for p in parts]), cat([p.category for p in parts]),
                                cat([p.truncated for p in parts]), cat([p.occluded for p in parts]),
                                cat([p.bbox2d for p in parts]), Boxes.trusted(cat([p.boxes.bev for p in parts])))
    return _FlatTruth(truth, start)


@dataclass(frozen=True)
class _SortedEstimates:
    start: NDArray[np.int64]  #: rows of frame k: start[k]:start[k + 1] (table order within a frame)
    bev: NDArray[np.float64]
    score: NDArray[np.float64]
    track_id: NDArray[np.int64]

    @property
    def n(self) -> int:
        return int(self.start[-1])


def _frame_sorted_estimates(table: EstimateTable, frames: NDArray[np.int64]) -> _SortedEstimates:
    order = np.argsort(table.frame, kind="stable")
    lo = np.searchsorted(table.frame[order], frames, side="left")
    hi = np.searchsorted(table.frame[order], frames, side="right")
    counts = hi - lo
    start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    rows = order[np.repeat(lo - start[:-1], counts) + np.arange(start[-1])] if start[-1] else order[:0]
    return _SortedEstimates(start, np.ascontiguousarray(table.boxes.bev[rows]),
                            np.ascontiguousarray(table.score[rows], np.float64),
                            np.ascontiguousarray(table.track_id[rows], np.int64))


def _offsets(mask: NDArray[np.bool_], start: NDArray[np.int64]) -> NDArray[np.int64]:
    """Where each frame's ``True`` rows of ``mask`` start among all ``True`` rows (frames cut by ``start``)."""
    return np.concatenate([[0], np.cumsum(mask)]).astype(np.int64)[start]


def _frame_records(frames: NDArray, gt: _FlatTruth, scored: NDArray, rel_scored: NDArray, rel_start: NDArray,
                   est: _SortedEstimates, keep: NDArray, gt_row: NDArray, match_iou: NDArray, iou_start: NDArray,
                   flat_iou: NDArray) -> list[FrameMatches]:
    """Cut the sequence-wide results into :class:`FrameMatches` (views of shared arrays, no per-frame work)."""
    kept = np.flatnonzero(keep)
    kept_start = _offsets(keep, est.start)
    frame_of = np.repeat(np.arange(len(frames)), np.diff(kept_start))
    row = gt_row[kept]  # among the frame's relevant GT, -1 for none
    matched = row >= 0
    rel_global = rel_start[frame_of] + np.maximum(row, 0)
    is_tp = np.zeros(len(kept), bool)
    is_tp[matched] = rel_scored[rel_global[matched]]
    scored_before = np.concatenate([[0], np.cumsum(rel_scored)]).astype(np.int64)
    # The matched GT's position among its frame's scored GT (what the identity metrics index).
    est_gt_row = np.full(len(kept), -1, np.int64)
    est_gt_row[is_tp] = scored_before[rel_global[is_tp]] - scored_before[rel_start[frame_of[is_tp]]]
    ids, scores, ious = est.track_id[kept], est.score[kept], match_iou[kept]
    ignored = matched & ~is_tp
    gt_scored_ids = gt.truth.track_id[scored]
    scored_start = _offsets(scored, gt.start)
    out = []
    for f, frame in enumerate(frames.tolist()):
        a, b = kept_start[f], kept_start[f + 1]
        r0, r1 = rel_start[f], rel_start[f + 1]
        iou = flat_iou[iou_start[f]:iou_start[f + 1]].reshape(r1 - r0, b - a)
        out.append(FrameMatches(
            frame=frame, est_track_id=ids[a:b], est_score=scores[a:b], est_gt_row=est_gt_row[a:b],
            est_iou=ious[a:b], est_is_tp=is_tp[a:b], est_is_ignored=ignored[a:b],
            gt_track_id=gt_scored_ids[scored_start[f]:scored_start[f + 1]], iou_scored=iou[rel_scored[r0:r1]]))
    return out


def empty_ground_truth(frame: int) -> GroundTruth:
    return GroundTruth(frame, np.zeros(0, np.int64), np.zeros(0, np.int8), np.zeros(0), np.zeros(0, np.int64),
                       np.zeros((0, 4)), Boxes.empty())
