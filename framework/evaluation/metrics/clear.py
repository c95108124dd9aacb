"""CLEAR MOT metrics (MOTA, MOTP, ID switches) and the trajectory counts MT/PT/ML and Frag.

Sources: K. Bernardin and R. Stiefelhagen, "Evaluating Multiple Object Tracking Performance: The
CLEAR MOT Metrics", EURASIP JIVP 2008 (MOTA, MOTP, the matching that keeps previous
correspondences); Y. Li, C. Huang and R. Nevatia, "Learning to associate: HybridBoosted multi-target
tracker for crowded scene", CVPR 2009 (MT/PT/ML, Frag). Conventions follow TrackEval's ``CLEAR``
class (J. Luiten and A. Hoffhues, 2020), which is used as a test oracle; every place where its
behaviour is a choice rather than a definition is listed in :func:`clear_metrics`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from framework.assignment import forced_pairs, linear_sum_assignment
from framework.evaluation.metrics.data import SequenceMatches, dense_ids

#: Tolerance of the threshold tests, as in TrackEval (machine epsilon of float64).
EPS = float(np.finfo(float).eps)
#: Bonus added to the score of a pair that continues the previous frame's assignment.
CONTINUATION_BONUS = 1000.0

#: Integer fields, summed by :func:`combine_clear`.
COUNT_FIELDS = ("TP", "FN", "FP", "IDSW", "MT", "PT", "ML", "Frag")


def clear_metrics(seq: SequenceMatches, threshold: float = 0.5) -> dict[str, Any]:
    """CLEAR MOT metrics of one sequence.

    Matching, frame by frame: :func:`match_frame`. Counts: ``TP`` = matches, ``FN`` = unmatched GT,
    ``FP`` = unmatched tracker detections. ``IDSW`` counts a matched GT whose tracker id differs from
    the id it was *last* matched to, in any earlier frame, however long ago (last-matched convention;
    a GT's first match is never a switch).

        MOTA = (TP − FP − IDSW) / max(1, TP + FN)  ( = 1 − (FN + FP + IDSW) / n_gt )
        MODA = (TP − FP) / max(1, TP + FN)
        MOTP = Σ_TP s_ij / max(1, TP)
        Recall = TP / max(1, TP + FN),  Precision = TP / max(1, TP + FP)

    Trajectory counts MT/PT/ML and Frag: :func:`_trajectory_counts`.

    TrackEval behaviours reproduced on purpose:

    - A frame with no GT or no tracker detection is skipped entirely for the matching state: the
      "previous frame" assignment used for the continuation bonus and for ``Frag`` is that of the
      last frame that had both. Hence a GT that is missed only because the tracker output was empty
      in a frame is *not* fragmented, while a miss in a frame with some other tracker box is.
    - A sequence with no tracker detection or no GT: :func:`_empty_sequence`.

    Parameters
    ----------
    seq
        Per-frame ids and similarities.
    threshold
        Minimum similarity of a TP (KITTI/TrackEval default 0.5).

    Returns
    -------
    dict
        ``TP, FN, FP, IDSW, MT, PT, ML, Frag`` (int), ``MOTP_sum`` (float, the summed similarity of
        the TPs, needed by :func:`combine_clear`) and the ratios ``MOTA, MODA, MOTP, Recall,
        Precision, MTR, PTR, MLR`` (float).
    """
    res: dict[str, Any] = dict.fromkeys(COUNT_FIELDS, 0)
    res["MOTP_sum"] = 0.0
    ids = dense_ids(seq)
    num_gt_ids = len(ids.gt_values)
    if seq.num_tracker_dets == 0 or seq.num_gt_dets == 0:
        return _empty_sequence(res, seq, num_gt_ids)

    frames_present = np.zeros(num_gt_ids, dtype=np.int64)
    frames_matched = np.zeros(num_gt_ids, dtype=np.int64)
    track_starts = np.zeros(num_gt_ids, dtype=np.int64)
    # Tracker index each GT was last matched to (-1: never), and matched to in the previous frame.
    last_match = np.full(num_gt_ids, -1, dtype=np.int64)
    prev_frame_match = np.full(num_gt_ids, -1, dtype=np.int64)

    for gt, trk, sim in zip(ids.gt, ids.tracker, seq.similarity, strict=True):
        if len(gt) == 0:
            res["FP"] += len(trk)
            continue
        frames_present[gt] += 1
        if len(trk) == 0:
            res["FN"] += len(gt)
            continue

        rows, cols = match_frame(prev_frame_match[gt], trk, sim, threshold)
        matched_gt, matched_trk = gt[rows], trk[cols]

        previous = last_match[matched_gt]
        res["IDSW"] += int(np.count_nonzero((previous >= 0) & (previous != matched_trk)))
        last_match[matched_gt] = matched_trk

        was_untracked = prev_frame_match < 0
        prev_frame_match[:] = -1
        prev_frame_match[matched_gt] = matched_trk
        track_starts += was_untracked & (prev_frame_match >= 0)
        frames_matched[matched_gt] += 1

        res["TP"] += len(rows)
        res["FN"] += len(gt) - len(rows)
        res["FP"] += len(trk) - len(rows)
        res["MOTP_sum"] += float(sim[rows, cols].sum())

    return _final_fields(_trajectory_counts(res, frames_matched, frames_present, track_starts))


def match_frame(previous: np.ndarray, trk: np.ndarray, sim: np.ndarray, threshold: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The (GT row, tracker column) pairs matched in one frame.

    Bernardin and Stiefelhagen 2008, §2.1.1, in TrackEval's form: a pair (GT ``i``, tracker ``j``) can
    match only if ``s_ij >= threshold - eps`` (``eps`` = float64 machine epsilon). Among the allowed
    pairs the Hungarian algorithm (:func:`scipy.optimize.linear_sum_assignment`) maximises

        ``score_ij = 1000 · [j was matched to i in the previous frame] + s_ij``,

    i.e. first the number of continued correspondences, then the total similarity. ``previous`` is the
    tracker index each of the frame's GT was matched to in the previous frame (-1: none).
    """
    continuing = previous[:, np.newaxis] == trk[np.newaxis, :]
    score = CONTINUATION_BONUS * continuing + sim
    score[sim < threshold - EPS] = 0.0
    # Forced (the positive scores form a matching): every optimum holds them; the solver's extra pairs
    # score 0 and are dropped by the `> EPS` test, as are the forced pairs' below it.
    pairs = forced_pairs(score > 0)
    rows, cols = pairs if pairs is not None else linear_sum_assignment(-score)
    kept = score[rows, cols] > EPS
    return rows[kept], cols[kept]


def _trajectory_counts(res: dict[str, Any], frames_matched: np.ndarray, frames_present: np.ndarray,
                       track_starts: np.ndarray) -> dict[str, Any]:
    """Add MT/PT/ML and Frag (Li et al. 2009) to ``res``.

    With ``r`` = fraction of a GT id's frames in which it is matched: ``MT`` = #{r > 0.8}, ``PT`` =
    #{0.2 <= r <= 0.8}, ``ML`` = the rest (note the strict ``>`` for MT and ``>=`` for PT, as TrackEval).
    ``Frag`` = Σ over GT ids of (number of times the id goes from "not matched in the previous frame" to
    "matched") − 1, for ids matched at least once. ``MTR``, ``PTR``, ``MLR`` divide by the number of GT ids.
    """
    ratio = frames_matched / np.maximum(frames_present, 1)
    res["MT"] = int(np.count_nonzero(ratio > 0.8))
    res["PT"] = int(np.count_nonzero(ratio >= 0.2)) - res["MT"]
    res["ML"] = len(frames_present) - res["MT"] - res["PT"]
    res["Frag"] = int(np.maximum(track_starts - 1, 0).sum())
    return res


def _empty_sequence(res: dict[str, Any], seq: SequenceMatches, num_gt_ids: int) -> dict[str, Any]:
    """A sequence with no tracker detection or no GT, as TrackEval scores it.

    No tracker detection: ``FN = n_gt_dets``, ``ML = n_gt_ids`` and ``MLR = 1``; no GT: ``FP =
    n_tracker_dets``, ``MLR = 1`` and MOTA = MODA = 0 (not −FP). :func:`combine_clear` recomputes ratios
    from the counts, so those FPs still count in a combined MOTA.
    """
    res["FN"] = seq.num_gt_dets
    res["FP"] = seq.num_tracker_dets
    res["ML"] = num_gt_ids if seq.num_tracker_dets == 0 else 0
    res.update(dict.fromkeys(("MOTA", "MODA", "MOTP", "Recall", "Precision", "MTR", "PTR"), 0.0))
    res["MLR"] = 1.0
    return res


def _final_fields(res: dict[str, Any]) -> dict[str, Any]:
    """Add the ratios computed from the counts (see :func:`clear_metrics` for the formulas)."""
    tp, fn, fp, idsw = res["TP"], res["FN"], res["FP"], res["IDSW"]
    num_gt = max(1.0, tp + fn)
    num_gt_ids = max(1.0, res["MT"] + res["PT"] + res["ML"])
    res["MOTA"] = (tp - fp - idsw) / num_gt
    res["MODA"] = (tp - fp) / num_gt
    res["MOTP"] = res["MOTP_sum"] / max(1.0, tp)
    res["Recall"] = tp / num_gt
    res["Precision"] = tp / max(1.0, tp + fp)
    res["MTR"] = res["MT"] / num_gt_ids
    res["PTR"] = res["PT"] / num_gt_ids
    res["MLR"] = res["ML"] / num_gt_ids
    return res


def combine_clear(results: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Combine per-sequence :func:`clear_metrics` results (TrackEval ``combine_sequences``).

    The counts ``TP, FN, FP, IDSW, MT, PT, ML, Frag`` and ``MOTP_sum`` are summed over sequences and
    every ratio is recomputed from the sums with the formulas of :func:`clear_metrics`.

    Parameters
    ----------
    results
        Per-sequence results; an empty sequence of results gives all-zero counts.

    Returns
    -------
    dict
        The same keys as :func:`clear_metrics`.
    """
    res: dict[str, Any] = {key: int(sum(r[key] for r in results)) for key in COUNT_FIELDS}
    res["MOTP_sum"] = float(sum(r["MOTP_sum"] for r in results))
    return _final_fields(res)
