"""CLEAR ID switches along the threshold sweep (``curves.csv`` column ``clear_id_switches``, panel 3).

Why a module of its own: unlike the paper's previous-frame count, CLEAR's last-matched count cannot be
accumulated along the sweep, since which estimate a ground truth is matched to in a frame depends on the
previous frame's matching (:func:`~framework.evaluation.metrics.clear.clear_metrics`). Running
``clear_metrics`` at each sampled threshold costs ~0.1 s on the paper scenes (a Python loop over ~2200
frames), more than the rest of the evaluation for a few dozen points. This computes exactly the same count
faster, from one observation: in a frame where the allowed pairs (IoU ≥ the matching threshold, among the kept
estimates) already form a matching — almost every frame — CLEAR keeps exactly those pairs, whatever the previous
frame; only the other ("ambiguous") frames need the sequential Hungarian step with the continuation bonus,
done with CLEAR's own :func:`~framework.evaluation.metrics.clear.match_frame`. The switches then follow from
the matches alone (a GT matched to another tracker id than at its previous match). Tests pin it to
``clear_metrics`` on random sequences and on a real run.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from framework.evaluation.metrics.clear import EPS, match_frame
from framework.evaluation.prepare import FrameMatches

#: Points of the sweep at which the CLEAR switches are counted: evenly spaced in recall from
#: :data:`CLEAR_CURVE_FROM` (the figure's left edge) to the highest recall.
CLEAR_CURVE_POINTS = 60
CLEAR_CURVE_FROM = 0.4


@dataclass(frozen=True)
class _ScenePairs:
    """The candidate pairs of one scene, threshold-free: (frame, GT, estimate) with IoU ≥ the matching IoU."""

    frame: NDArray[np.int64]
    gt: NDArray[np.int64]          #: GT track id
    trk: NDArray[np.int64]         #: dense tracker id (≥ 0)
    score: NDArray[np.float64]     #: the estimate's score
    gt_slot: NDArray[np.int64]     #: index of (frame, GT row) over the scene
    est_slot: NDArray[np.int64]    #: index of (frame, estimate column) over the scene
    top_score: NDArray[np.float64]  #: per frame: best score of a non-ignored estimate (-inf: none)
    has_gt: NDArray[np.bool_]
    dense: list[NDArray[np.int64]]  #: per frame: dense tracker id of each estimate


def _scene_pairs(matches: Sequence[FrameMatches], iou_threshold: float) -> _ScenePairs:
    ids = np.unique(np.concatenate([m.est_track_id for m in matches])) if matches else np.zeros(0, np.int64)
    parts: dict[str, list] = {k: [] for k in ("frame", "gt", "trk", "score", "gt_slot", "est_slot")}
    top, has_gt, dense = [], [], []
    gt_base = est_base = 0
    for f, m in enumerate(matches):
        trk = np.searchsorted(ids, m.est_track_id)
        dense.append(trk)
        usable = ~m.est_is_ignored
        top.append(float(m.est_score[usable].max()) if usable.any() else -np.inf)
        has_gt.append(len(m.gt_track_id) > 0)
        rows, cols = np.nonzero((m.iou_scored >= iou_threshold - EPS) & usable[np.newaxis, :])
        parts["frame"].append(np.full(len(rows), f))
        parts["gt"].append(m.gt_track_id[rows])
        parts["trk"].append(trk[cols])
        parts["score"].append(m.est_score[cols])
        parts["gt_slot"].append(gt_base + rows)
        parts["est_slot"].append(est_base + cols)
        gt_base += len(m.gt_track_id)
        est_base += len(m.est_track_id)
    cat = {k: np.concatenate(v) if v else np.zeros(0, np.int64) for k, v in parts.items()}
    return _ScenePairs(cat["frame"].astype(np.int64), cat["gt"].astype(np.int64), cat["trk"].astype(np.int64),
                       cat["score"].astype(np.float64), cat["gt_slot"].astype(np.int64),
                       cat["est_slot"].astype(np.int64), np.asarray(top, np.float64), np.asarray(has_gt, bool),
                       dense)


def _scene_switches(matches: Sequence[FrameMatches], pairs: _ScenePairs, threshold: float,
                    iou_threshold: float) -> int:
    """CLEAR's ``IDSW`` of one scene at score ``threshold`` (see the module docstring)."""
    kept = pairs.score >= threshold
    if not kept.any():
        return 0  # no pair can match: no switch
    per_gt = np.bincount(pairs.gt_slot[kept], minlength=int(pairs.gt_slot.max()) + 1)
    per_est = np.bincount(pairs.est_slot[kept], minlength=int(pairs.est_slot.max()) + 1)
    crowded = kept & ((per_gt[pairs.gt_slot] > 1) | (per_est[pairs.est_slot] > 1))
    ambiguous = set(np.unique(pairs.frame[crowded]).tolist())
    forced = kept & ~np.isin(pairs.frame, list(ambiguous))
    frames, gts, trks = [pairs.frame[forced]], [pairs.gt[forced]], [pairs.trk[forced]]
    if ambiguous:
        active = pairs.has_gt & (pairs.top_score >= threshold)  # frames CLEAR's matching state passes through
        order = np.flatnonzero(forced)  # sorted by frame: pairs were built frame after frame
        solved: dict[int, tuple[NDArray, NDArray]] = {}
        last_active = -1
        for f in range(len(matches)):
            if f in ambiguous:
                m = matches[f]
                if last_active in solved:
                    before_gt, before_trk = solved[last_active]
                else:
                    lo, hi = np.searchsorted(pairs.frame[order], [last_active, last_active + 1])
                    before_gt, before_trk = pairs.gt[order[lo:hi]], pairs.trk[order[lo:hi]]
                previous = np.full(len(m.gt_track_id), -1, np.int64)
                where = {int(g): int(t) for g, t in zip(before_gt, before_trk, strict=True)}
                for row, g in enumerate(m.gt_track_id.tolist()):
                    previous[row] = where.get(g, -1)
                keep = ~m.est_is_ignored & (m.est_score >= threshold)
                trk = pairs.dense[f][keep]
                rows, cols = match_frame(previous, trk, m.iou_scored[:, keep], iou_threshold)
                solved[f] = (m.gt_track_id[rows], trk[cols])
                frames.append(np.full(len(rows), f))
                gts.append(m.gt_track_id[rows])
                trks.append(trk[cols])
            if active[f]:
                last_active = f
    frame, gt, trk = (np.concatenate(x).astype(np.int64) for x in (frames, gts, trks))
    order = np.lexsort((frame, gt))
    gt, trk = gt[order], trk[order]
    return int(np.count_nonzero((gt[1:] == gt[:-1]) & (trk[1:] != trk[:-1])))


def clear_switches_at(matches: Sequence[Sequence[FrameMatches]], thresholds: Sequence[float],
                      iou_threshold: float) -> NDArray[np.int64]:
    """CLEAR ID switches summed over the scenes at each score threshold (an estimate is kept when ≥ it)."""
    scenes = [_scene_pairs(m, iou_threshold) for m in matches]
    return np.array([sum(_scene_switches(m, p, float(t), iou_threshold) for m, p in zip(matches, scenes, strict=True))
                     for t in thresholds], dtype=np.int64)


def clear_switch_curve(curve_threshold: NDArray[np.float64], curve_recall: NDArray[np.float64],
                       operating_threshold: float, matches: Sequence[Sequence[FrameMatches]], iou_threshold: float,
                       points: int = CLEAR_CURVE_POINTS) -> NDArray[np.float64]:
    """The ``clear_id_switches`` column: counts at about ``points`` points of the sweep, NaN elsewhere.

    The points are the first of the sweep at ``points`` recalls evenly spaced from :data:`CLEAR_CURVE_FROM` to
    the highest, the run's operating point (the last point at or above ``operating_threshold``, as
    :func:`~framework.evaluation.evaluate.operating_point_at` chooses it: there the value equals
    ``metrics["clear_id_switches"]``) and the last point.
    """
    out = np.full(len(curve_threshold), np.nan)
    if len(out) == 0:
        return out
    top = float(curve_recall.max())
    wanted = np.linspace(min(CLEAR_CURVE_FROM, top), top, points)
    chosen = set(np.searchsorted(curve_recall, wanted, side="left").clip(0, len(out) - 1).tolist())
    chosen.add(len(out) - 1)
    above = np.flatnonzero(curve_threshold >= operating_threshold)
    if len(above):
        chosen.add(int(above[-1]))
    index = sorted(chosen)
    out[index] = clear_switches_at(matches, curve_threshold[index], iou_threshold)
    return out


__all__ = ["CLEAR_CURVE_FROM", "CLEAR_CURVE_POINTS", "clear_switch_curve", "clear_switches_at"]
