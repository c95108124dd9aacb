"""Evaluate one run: the paper's metrics plus standard CLEAR, HOTA and IDF1, from written tables.

``python -m framework.evaluation RUN_DIR`` re-scores a finished run from its ``estimates/`` and
``predictions/`` files and its ``metrics.json`` scene list, without running any tracker.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from framework.evaluation.metrics.clear import clear_metrics, combine_clear
from framework.evaluation.metrics.data import SequenceMatches
from framework.evaluation.metrics.hota import combine_hota, hota_metrics
from framework.evaluation.metrics.identity import combine_identity, identity_metrics
from framework.evaluation.paper import Records, best_operating_point, sequence_records, sweep
from framework.evaluation.prepare import EvalParams, FrameMatches, match_sequence
from framework.tables import EstimateTable
from framework.types import Calibration, GroundTruth


@dataclass(frozen=True)
class SceneData:
    """What the evaluation needs of one scene."""

    sequence: int
    first_frame: int
    end_frame: int  #: exclusive
    labels: dict[int, GroundTruth]
    calibration: Calibration
    estimates: EstimateTable
    predictions: EstimateTable | None = None


def _standard_inputs(matches: list[FrameMatches], threshold: float) -> SequenceMatches:
    """Per-frame ids and similarities of scored GT and the estimates kept at ``threshold``.

    Estimates matched to ignored ground truth were removed by the shared matching (TrackEval's
    distractor preprocessing plays the same role), so every metric sees the same estimates.
    """
    gt_ids, trk_ids, sims = [], [], []
    for m in matches:
        keep = (~m.est_is_ignored) & (m.est_score >= threshold)
        gt_ids.append(m.gt_track_id)
        trk_ids.append(m.est_track_id[keep])
        sims.append(m.iou_scored[:, keep])
    return SequenceMatches(gt_ids=gt_ids, tracker_ids=trk_ids, similarity=sims)


def evaluate_scenes(scenes: list[SceneData], params: EvalParams) -> tuple[dict, pd.DataFrame, pd.DataFrame]:
    """Score every scene; return (metrics, current-estimate curves, prediction curves)."""
    matches, records = [], []
    pred_records = []
    for scene in scenes:
        frames = np.arange(scene.first_frame, scene.end_frame)
        m = match_sequence(scene.labels, scene.estimates, frames, scene.calibration, params, params.iou_threshold)
        matches.append(m)
        records.append(sequence_records(m, params.close_fit_iou))
        if scene.predictions is not None:
            pred_frames = np.arange(scene.first_frame + params.prediction_frames, scene.end_frame)
            pm = match_sequence(scene.labels, scene.predictions, pred_frames, scene.calibration, params,
                                params.prediction_iou)
            pred_records.append(sequence_records(pm, params.close_fit_iou))
    all_records = Records.concatenate(records)
    curves = sweep(all_records)
    best = best_operating_point(curves, all_records.n_gt)
    standard = [_standard_inputs(m, best["threshold"]) for m in matches]
    clear = combine_clear([clear_metrics(s, params.iou_threshold) for s in standard])
    hota = combine_hota([hota_metrics(s) for s in standard])
    ident = combine_identity([identity_metrics(s, params.iou_threshold) for s in standard])
    metrics = {
        "n_gt": all_records.n_gt,
        "n_vehicles": int(sum(len({int(i) for f in m for i in f.gt_track_id}) for m in matches)),
        **best,
        "clear_mota": 100.0 * float(clear["MOTA"]),
        "clear_motp": 100.0 * float(clear["MOTP"]),
        "clear_id_switches": int(clear["IDSW"]),
        "hota": 100.0 * float(hota["HOTA"]),
        "deta": 100.0 * float(hota["DetA"]),
        "assa": 100.0 * float(hota["AssA"]),
        "idf1": 100.0 * float(ident["IDF1"]),
        "frames": int(sum(s.end_frame - s.first_frame for s in scenes)),
    }
    curve_frame = pd.DataFrame({k: getattr(curves, k) for k in (
        "threshold", "recall", "precision", "close_fit_recall", "id_switches", "mota", "tp", "fp", "motp")})
    pred_frame = pd.DataFrame(columns=["threshold", "recall", "precision"])
    if pred_records:
        pred = Records.concatenate(pred_records)
        pc = sweep(pred)
        pred_frame = pd.DataFrame({"threshold": pc.threshold, "recall": pc.recall, "precision": pc.precision})
        metrics["prediction_n_gt"] = pred.n_gt
        metrics["prediction_max_recall"] = float(pc.recall.max()) if len(pc.recall) else 0.0
    return metrics, curve_frame, pred_frame
