"""Evaluate one run: the paper's metrics plus standard CLEAR, HOTA and IDF1, from written tables.

The scenes are matched once and the run's threshold chosen once (:func:`prepare_inputs`); then every
registered metric (:mod:`framework.evaluation.metrics.registry`: the framework's and the plugins') is computed
from that one :class:`~framework.evaluation.metrics.base.MetricInputs`, so this module names no metric.

``python -m framework.evaluation RUN_DIR`` re-scores a finished run from its ``estimates/`` and
``predictions/`` files and its ``metrics.json`` scene list, without running any tracker.

Besides the headline numbers, the metrics carry ``per_scene`` (each scene's numbers,
:mod:`framework.evaluation.scene_results`) and ``per_scene_sums`` / ``per_block``: the sums behind MOTA and HOTA
for each scene and each block of frames (:mod:`framework.evaluation.units`), from which
:mod:`framework.reports.uncertainty` bootstraps intervals. They are computed from the same matches and at the
same threshold, and do not change any headline number.

``evaluate_scenes(..., threshold=τ)`` scores at a *fixed* threshold instead of the best one (the held-out
protocol: τ chosen on scenes 10–20, :mod:`framework.heldout`); :func:`rescore_at` does it from a finished run's
written estimates. Without ``threshold`` nothing changes.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from framework.estimates import EstimateTable
from framework.evaluation.clear_curve import clear_switch_curve
from framework.evaluation.metrics.base import MetricInputs, MetricSpec, SceneData
from framework.evaluation.metrics.data import SequenceMatches
from framework.evaluation.metrics.paper import (
    Curves,
    Records,
    best_operating_point,
    point_of_sweep,
    sequence_records,
    sweep,
)
from framework.evaluation.metrics.registry import compute_metrics, installed_metrics
from framework.evaluation.prepare import EvalParams, FrameMatches, match_sequence

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["SceneData", "evaluate_scenes", "load_run_scenes", "operating_point_at", "prepare_inputs", "rescore_at",
           "score_scenes"]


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
    return SequenceMatches.from_arrays(gt_ids, trk_ids, sims)


def operating_point_at(curves: Curves, n_gt: int, threshold: float) -> dict[str, float]:
    """What :func:`~framework.evaluation.metrics.paper.best_operating_point` reports, at the fixed ``threshold``.

    An estimate is kept when its score is ≥ ``threshold``. The sweep is evaluated at each distinct score,
    highest first, and each point keeps every record scoring at least its own threshold, so the point with the
    *smallest* threshold ≥ ``threshold`` keeps exactly the records ≥ ``threshold``. When no score reaches
    ``threshold`` nothing is kept (MOTA 0, as reporting nothing). Unlike the best point, MOTA can be negative
    here: a threshold chosen on other scenes may keep more false positives than true ones.
    """
    above = np.flatnonzero(curves.threshold >= threshold)
    if len(above) == 0:
        return {"mota": 0.0, "motp": 0.0, "threshold": float(threshold), "recall": 0.0, "precision": 1.0,
                "id_switches": 0, "tp": 0, "fp": 0, "fn": int(n_gt)}
    return point_of_sweep(curves, n_gt, int(above[-1]), float(threshold))


def prepare_inputs(scenes: list[SceneData], params: EvalParams, threshold: float | None = None) -> MetricInputs:
    """Match every scene once, sweep the threshold and choose the run's operating point: what every metric reads.

    ``threshold=None``: the best threshold of the sweep (the paper's protocol); else the fixed ``threshold``.
    """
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
    if threshold is None:
        best = best_operating_point(curves, all_records.n_gt)
    else:
        best = operating_point_at(curves, all_records.n_gt, float(threshold))
    pred = Records.concatenate(pred_records) if pred_records else None
    return MetricInputs(scenes=scenes, params=params, matches=matches, records=records, all_records=all_records,
                        curves=curves, operating_point=best, fixed_threshold=threshold,
                        standard=[_standard_inputs(m, best["threshold"]) for m in matches],
                        prediction_records=pred, prediction_curves=sweep(pred) if pred is not None else None)


def score_scenes(scenes: list[SceneData], params: EvalParams, threshold: float | None = None,
                 metrics: Sequence[MetricSpec] | None = None) -> tuple[dict, MetricInputs]:
    """The metrics of :func:`evaluate_scenes` and the inputs they were computed from, without the curve tables."""
    inputs = prepare_inputs(scenes, params, threshold)
    result = compute_metrics(installed_metrics() if metrics is None else metrics, inputs)
    if threshold is not None:
        result["threshold_policy"] = "fixed"
    return result, inputs


def evaluate_scenes(scenes: list[SceneData], params: EvalParams, threshold: float | None = None,
                    metrics: Sequence[MetricSpec] | None = None) -> tuple[dict, pd.DataFrame, pd.DataFrame]:
    """Score every scene; return (metrics, current-estimate curves, prediction curves).

    ``threshold=None`` (the default, the paper's protocol): every metric at the best threshold of the sweep.
    ``threshold=τ``: every metric — MOTA, MOTP, HOTA, IDF1 and the per-unit counts — at τ instead
    (:func:`operating_point_at`), with ``metrics["threshold_policy"] = "fixed"``; the curves are the same.
    ``metrics``: the metrics to compute, in order; by default every installed one (the framework's and the
    plugins', :func:`framework.evaluation.metrics.registry.installed_metrics`).
    """
    import pandas as pd  # here, not at the top: re-scoring (score_scenes) needs no tables, nor pandas' import time

    result, inputs = score_scenes(scenes, params, threshold, metrics)
    curves = inputs.curves
    curve_frame = pd.DataFrame({k: getattr(curves, k) for k in (
        "threshold", "recall", "precision", "close_fit_recall", "id_switches", "mota", "tp", "fp", "motp")})
    curve_frame["clear_id_switches"] = clear_switch_curve(curves.threshold, curves.recall,
                                                          float(inputs.operating_point["threshold"]),
                                                          inputs.matches, params.iou_threshold)
    pred_frame = pd.DataFrame(columns=["threshold", "recall", "precision"])
    if inputs.prediction_curves is not None:
        pc = inputs.prediction_curves
        pred_frame = pd.DataFrame({"threshold": pc.threshold, "recall": pc.recall, "precision": pc.precision})
    return result, curve_frame, pred_frame


def load_run_scenes(run_dir: Path, predictions: bool = True) -> tuple[list[SceneData], EvalParams]:
    """The scenes of a finished run, read from its ``metrics.json``, ``estimates/`` (and ``predictions/``).

    The same reading as ``python -m framework.evaluation RUN_DIR`` (:func:`framework.evaluation.__main__.rescore`):
    the scene list, evaluation policy and dataset root of the run's ``metrics.json``, the labels and calibration
    of that root. ``predictions=False`` skips the prediction tables (nothing at a score threshold uses them).
    """
    import json

    from framework.kitti.calib import read_calibration
    from framework.kitti.labels import read_tracking_labels
    from framework.kitti.layout import KittiTrackingRoot

    run_dir = Path(run_dir)
    stored = json.loads((run_dir / "metrics.json").read_text())
    config = stored["config"]
    params = EvalParams(**{**config["eval"], "scored_classes": tuple(config["eval"]["scored_classes"])})
    root = KittiTrackingRoot(Path(config["dataset_root"]))
    scenes = []
    for sequence, first, end in stored["scenes"]:
        pred = None
        if predictions:
            table = EstimateTable.read_kitti_text(run_dir / "predictions" / f"{sequence:04d}.txt")
            pred = table if len(table) else None
        scenes.append(SceneData(sequence, first, end, read_tracking_labels(root.label_path(sequence)),
                                read_calibration(root.calib_path(sequence)),
                                EstimateTable.read_kitti_text(run_dir / "estimates" / f"{sequence:04d}.txt"), pred))
    return scenes, params


def rescore_at(run_dir: Path, threshold: float) -> dict:
    """The metrics of a finished run at the fixed score ``threshold``, from its written estimates.

    Every number (MOTA, HOTA, the per-scene and per-block counts behind the bootstrap intervals) is what
    :func:`evaluate_scenes` gives with ``threshold``; the prediction metrics are left out.
    """
    scenes, params = load_run_scenes(run_dir, predictions=False)
    return score_scenes(scenes, params, threshold=threshold)[0]
