"""The paper's metrics: threshold sweep, four panels, MOTA and MOTP (SPEC §2.4).

From the match records of :mod:`framework.evaluation.prepare`, every kept estimate becomes one
record ``(score, tp, good, switch)``: ``tp`` when it matched a scored ground truth at IoU > 0.3,
``good`` when that match also has IoU > 0.7, ``switch`` when the ground truth was matched in the
*immediately previous* frame to a different track id (the authors' and the KITTI devkit's
convention). Estimates matched to ignored ground truth are dropped. Sweeping a threshold τ over
the scores, in descending order, gives at each distinct τ:

* recall = TP(≥τ) / n_gt, precision = TP(≥τ) / records(≥τ)   (panel 1)
* close-fit recall = good(≥τ) / n_gt                       (panel 2)
* ID switches = switch(≥τ), cumulative                     (panel 3)
* MOTA(τ) = 1 − (FN + FP + IDSW) / n_gt = (2·TP − records − IDSW) / n_gt; the table reports the
  best τ for each method (an oracle threshold, as the paper) and MOTP = mean BEV IoU of the true
  positives at that τ (the paper names MOTP but never computes it; this is our BEV reading).

Panel 4 is the same precision/recall sweep for the 1-second-ahead predictions at IoU 0.1.

Note on the ID switches: they are computed once with every estimate, then counted above τ, so a
switch involving a low-score estimate is dropped with it. This is the authors' approximation; the
standard last-matched CLEAR count at the chosen τ is reported beside it (``clear_id_switches``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from framework.evaluation.prepare import FrameMatches


@dataclass(frozen=True)
class Records:
    """One row per kept estimate over all evaluated frames, plus the count of scored GT."""

    score: NDArray[np.float64]
    tp: NDArray[np.bool_]
    good: NDArray[np.bool_]
    switch: NDArray[np.bool_]
    iou: NDArray[np.float64]
    n_gt: int

    @staticmethod
    def concatenate(parts: list[Records]) -> Records:
        """Records of several sequences."""
        return Records(*(np.concatenate([getattr(p, f) for p in parts]) if parts else np.zeros(0)
                         for f in ("score", "tp", "good", "switch", "iou")), n_gt=sum(p.n_gt for p in parts))


def sequence_records(matches: list[FrameMatches], close_fit_iou: float) -> Records:
    """Records of one sequence, with the paper's previous-frame switch rule."""
    scores, tps, goods, switches, ious = [], [], [], [], []
    previous: dict[int, int] = {}
    n_gt = 0
    for index, m in enumerate(matches):
        keep = ~m.est_is_ignored
        tp = m.est_is_tp[keep]
        gt_ids = np.where(m.est_is_tp, m.gt_track_id[np.maximum(m.est_gt_row, 0)] if len(m.gt_track_id) else -1, -1)
        current = dict(zip(gt_ids[m.est_is_tp].tolist(), m.est_track_id[m.est_is_tp].tolist(), strict=True))
        switch = np.zeros(len(m.est_track_id), bool)
        if index > 0:
            for row in np.flatnonzero(m.est_is_tp):
                before = previous.get(int(gt_ids[row]))
                switch[row] = before is not None and before != int(m.est_track_id[row])
        previous = current
        scores.append(m.est_score[keep])
        tps.append(tp)
        goods.append(tp & (m.est_iou[keep] > close_fit_iou))
        switches.append(switch[keep])
        ious.append(np.where(tp, m.est_iou[keep], 0.0))
        n_gt += len(m.gt_track_id)
    cat = (lambda xs, dt: np.concatenate(xs).astype(dt) if xs else np.zeros(0, dt))  # noqa: E731
    return Records(cat(scores, np.float64), cat(tps, bool), cat(goods, bool), cat(switches, bool),
                   cat(ious, np.float64), n_gt)


@dataclass(frozen=True)
class Curves:
    """The sweep at each distinct score threshold, highest threshold first."""

    threshold: NDArray[np.float64]
    recall: NDArray[np.float64]
    precision: NDArray[np.float64]
    close_fit_recall: NDArray[np.float64]
    id_switches: NDArray[np.int64]
    mota: NDArray[np.float64]
    tp: NDArray[np.int64]
    fp: NDArray[np.int64]
    motp: NDArray[np.float64]


def sweep(records: Records) -> Curves:
    """Evaluate the records at every distinct score threshold (SPEC §2.4 "Curves")."""
    order = np.argsort(-records.score, kind="stable")
    score = records.score[order]
    tp = np.cumsum(records.tp[order])
    good = np.cumsum(records.good[order])
    sw = np.cumsum(records.switch[order])
    iou_sum = np.cumsum(records.iou[order])
    count = np.arange(1, len(score) + 1)
    # Evaluate only at the last record of each run of equal scores (a threshold keeps all ties).
    last = np.flatnonzero(np.append(score[1:] != score[:-1], True)) if len(score) else np.zeros(0, np.int64)
    n = max(records.n_gt, 1)
    tp_at, count_at = tp[last], count[last]
    with np.errstate(divide="ignore", invalid="ignore"):
        motp = np.where(tp_at > 0, iou_sum[last] / np.maximum(tp_at, 1), 0.0)
    return Curves(
        threshold=score[last],
        recall=tp_at / n,
        precision=tp_at / count_at,
        close_fit_recall=good[last] / n,
        id_switches=sw[last].astype(np.int64),
        mota=(2 * tp_at - count_at - sw[last]) / n,
        tp=tp_at.astype(np.int64),
        fp=(count_at - tp_at).astype(np.int64),
        motp=motp,
    )


def best_operating_point(curves: Curves, n_gt: int) -> dict[str, float]:
    """MOTA at the best threshold and everything measured there (reporting nothing gives MOTA 0)."""
    if len(curves.mota) == 0 or curves.mota.max() <= 0:
        return {"mota": 0.0, "motp": 0.0, "threshold": 1.0, "recall": 0.0, "precision": 1.0, "id_switches": 0,
                "tp": 0, "fp": 0, "fn": n_gt}
    i = int(np.argmax(curves.mota))
    return point_of_sweep(curves, n_gt, i, float(curves.threshold[i]))


def point_of_sweep(curves: Curves, n_gt: int, i: int, threshold: float) -> dict[str, float]:
    """Everything measured at point ``i`` of the sweep, reported at ``threshold`` (MOTA and MOTP in percent)."""
    return {
        "mota": 100.0 * float(curves.mota[i]),
        "motp": 100.0 * float(curves.motp[i]),
        "threshold": float(threshold),
        "recall": float(curves.recall[i]),
        "precision": float(curves.precision[i]),
        "id_switches": int(curves.id_switches[i]),
        "tp": int(curves.tp[i]),
        "fp": int(curves.fp[i]),
        "fn": int(n_gt - curves.tp[i]),
    }
