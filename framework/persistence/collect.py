"""Run a detector over the scenes and match every frame to ground truth (no tracker).

The persistence analysis asks how the *detector* fails, so it runs only ``start_sequence`` and
``detect``, with exactly the inputs the runner would give (same ``SequenceInfo`` seeds, ego
motions, lidar source), and matches each frame with the evaluation's own
:func:`framework.evaluation.prepare.match_frame`, so "scored", "detected" and "false" mean here
what they mean in every metric of the project:

* a scored GT in a frame is an object "visible in the field of view" there; it is *detected* when
  a kept detection matches it at BEV IoU > 0.3;
* a *false detection* is a kept detection (inside the camera wedge and the image, not in a
  DontCare region) matched to neither a scored nor an ignored GT.

Detections are matched with their calibrated *probability* as the score (the matcher prefers the
more probable of two candidates), and the batches of a multi-sensor detector are stacked first.
The tracker's lidar needs are not consulted: no tracker runs, so lidar is resolved for the detector
alone (``needs_lidar(spec, settings.detector)``), otherwise exactly as :func:`framework.runner.run` resolves it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from framework.evaluation.prepare import empty_ground_truth, match_frame
from framework.kitti.layout import KittiTrackingRoot, resolve_scenes
from framework.plugins import Registry, build_registry
from framework.runner import (
    RunSettings,
    data_provenance,
    detection_batches,
    frame_inputs,
    lidar_for,
    load_scene,
    needs_lidar,
    scene_motions,
)
from framework.tracking.common import stack_detections
from framework.types import Boxes, Detections

MATCH_IOU = 0.3  #: the paper's "ok" match (evaluation panels 1 and 3, MOTA)


def stack_batches(batches: Sequence[Detections]) -> tuple[Boxes, NDArray[np.float64], NDArray[np.int64]]:
    """All batches of one frame stacked (:func:`framework.tracking.common.stack_detections`): (boxes, probabilities,
    batch index of each row).

    The calibrated probability (what the trackers weigh detections by) rather than the raw score, and
    the batch each row came from, so the analysis can say which sensor produced a false detection.
    """
    stacked = stack_detections(batches)
    index = np.repeat(np.arange(len(batches), dtype=np.int64), [len(d) for d in batches])
    return stacked.boxes, stacked.probability, index


@dataclass
class SceneRecords:
    """One scene's matched frames, flattened into columns.

    Attributes
    ----------
    sequence, first, end : the scene (end exclusive)
    motions : ``(end − first − 1, 4, 4)`` ``bev_motion(k − 1, k)`` for k = first + 1 .. end − 1
    gt_frame, gt_track, gt_detected : one row per (frame, scored GT)
    det_frame, det_xy, det_probability : one row per kept detection (after the evaluation filters)
    det_is_tp, det_is_ignored : matched to a scored / an ignored GT
    det_duplicate : false detection overlapping a scored GT at IoU > the match threshold (e.g. a second
        sensor's box on a car another detection already matched)
    det_sensor : sensor name of each kept detection
    """

    sequence: int
    first: int
    end: int
    motions: NDArray[np.float64]
    gt_frame: NDArray[np.int64]
    gt_track: NDArray[np.int64]
    gt_detected: NDArray[np.bool_]
    det_frame: NDArray[np.int64]
    det_xy: NDArray[np.float64]
    det_probability: NDArray[np.float64]
    det_is_tp: NDArray[np.bool_]
    det_is_ignored: NDArray[np.bool_]
    det_duplicate: NDArray[np.bool_]
    det_sensor: NDArray[np.str_]

    @property
    def det_is_false(self) -> NDArray[np.bool_]:
        """Kept detections matched to no GT at all."""
        return ~self.det_is_tp & ~self.det_is_ignored


@dataclass
class Collected:
    """Everything the analysis needs, plus where it came from."""

    detector: str
    scenes: list[SceneRecords]
    data: dict[str, Any] = field(default_factory=dict)
    n_raw_detections: int = 0


def collect(settings: RunSettings, registry: Registry | None = None, iou_threshold: float = MATCH_IOU
            ) -> Collected:
    """Run ``settings.detector`` on ``settings.scenes`` and match every frame (module docstring)."""
    from framework.inputs import recording

    with recording() as ledger:
        collected = _collect(settings, registry, iou_threshold)
        files = {p: d for p, d in ledger.finish().items() if p not in ledger.derived}
    from framework.identity import embedded_status

    embedded, foreign = embedded_status(files)
    collected.data.update({"embedded": embedded, "not_embedded": foreign[:20]})
    return collected


def _collect(settings: RunSettings, registry: Registry | None, iou_threshold: float) -> Collected:
    registry = registry or build_registry()
    det_spec = registry.get("detector", settings.detector["name"])
    detector = det_spec.build(settings.detector)
    root = KittiTrackingRoot(settings.dataset_root)
    scenes = resolve_scenes(settings.scenes, root)
    lidar = lidar_for(settings, root, scenes, needs_lidar(det_spec, settings.detector))
    records, pose_sources, n_raw = [], set(), 0
    for sequence, first, end in scenes:
        scene = load_scene(root, sequence, first, end, settings.seed)
        info, labels, calibration = scene.info, scene.labels, scene.info.calibration
        pose_sources.add(scene.pose_source)
        detector.start_sequence(info)
        motions = scene_motions(info, first)
        gt_cols: dict[str, list] = {"frame": [], "track": [], "detected": []}
        det_cols: dict[str, list] = {k: [] for k in ("frame", "xy", "p", "tp", "ign", "dup", "sensor")}
        for frame in tqdm(range(first, end), desc=f"persistence {det_spec.name} scene {sequence:04d}",
                          leave=False, disable=not settings.progress):
            inputs = frame_inputs(info, frame, first, settings.prediction_frames, motions, lidar)
            batches = detection_batches(detector.detect(inputs))
            boxes, prob, batch = stack_batches(batches)
            n_raw += len(prob)
            gt = labels.get(frame) or empty_ground_truth(frame)
            m = match_frame(gt, boxes, np.arange(len(prob)), prob, calibration, settings.eval, iou_threshold)
            detected = np.zeros(len(m.gt_track_id), bool)
            detected[m.est_gt_row[m.est_is_tp]] = True
            gt_cols["frame"].append(np.full(len(detected), frame))
            gt_cols["track"].append(m.gt_track_id)
            gt_cols["detected"].append(detected)
            rows = m.est_track_id
            false = ~m.est_is_tp & ~m.est_is_ignored
            overlap = (m.iou_scored > iou_threshold).any(axis=0) if len(m.gt_track_id) else np.zeros(len(rows), bool)
            det_cols["frame"].append(np.full(len(rows), frame))
            det_cols["xy"].append(boxes.bev[rows, :2])
            det_cols["p"].append(m.est_score)
            det_cols["tp"].append(m.est_is_tp)
            det_cols["ign"].append(m.est_is_ignored)
            det_cols["dup"].append(false & overlap)
            det_cols["sensor"].append(np.array([batches[b].sensor for b in batch[rows]], dtype=str))
        # Scene-relative motions: element i maps frame first + i into first + i + 1.
        within = (np.stack([info.bev_motion(k - 1, k) for k in range(first + 1, end)])
                  if end - first > 1 else np.zeros((0, 4, 4)))
        records.append(SceneRecords(
            sequence, first, end, within,
            np.concatenate(gt_cols["frame"]).astype(np.int64), np.concatenate(gt_cols["track"]).astype(np.int64),
            np.concatenate(gt_cols["detected"]).astype(bool),
            np.concatenate(det_cols["frame"]).astype(np.int64), np.concatenate(det_cols["xy"]).reshape(-1, 2),
            np.concatenate(det_cols["p"]), np.concatenate(det_cols["tp"]).astype(bool),
            np.concatenate(det_cols["ign"]).astype(bool), np.concatenate(det_cols["dup"]).astype(bool),
            np.concatenate(det_cols["sensor"]).astype(str),
        ))
    data = data_provenance(detector, pose_sources, lidar, settings, scenes, det_spec)
    return Collected(det_spec.name, records, data, n_raw)
