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
alone (``_needs_lidar(spec, {})``), otherwise exactly as :func:`framework.runner.run` resolves it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from framework.errors import InputError
from framework.evaluation.prepare import _empty_gt, match_frame
from framework.kitti.calib import read_calibration
from framework.kitti.labels import read_tracking_labels
from framework.kitti.layout import KittiTrackingRoot, resolve_scenes
from framework.kitti.poses import ego_poses_path, load_ego_poses
from framework.plugins import Registry, build_registry
from framework.runner import RunSettings, _batches, _lidar_provenance, _lidar_source, _needs_lidar, _resolve_lidar
from framework.types import Boxes, Detections, FrameInputs, SequenceInfo

MATCH_IOU = 0.3  #: the paper's "ok" match (evaluation panels 1 and 3, MOTA)


def stack_batches(batches: Sequence[Detections]) -> tuple[Boxes, NDArray[np.float64], NDArray[np.int64]]:
    """All batches of one frame stacked: (boxes, probabilities, batch index of each row).

    Like :func:`framework.tracking.common.concatenate_batches` but with the calibrated probability
    (what the trackers weigh detections by) instead of the raw score, and the batch each row came
    from, so the analysis can say which sensor produced a false detection.
    """
    parts = [(i, d) for i, d in enumerate(batches) if len(d)]
    if not parts:
        return Boxes.empty(), np.zeros(0), np.zeros(0, np.int64)
    boxes = Boxes.concatenate([d.boxes for _, d in parts])
    prob = np.concatenate([d.probability for _, d in parts])
    index = np.concatenate([np.full(len(d), i, np.int64) for i, d in parts])
    return boxes, prob, index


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


def _frame_inputs(info: SequenceInfo, frame: int, first: int, horizon: int, motions: NDArray | None,
                  lidar: Any) -> FrameInputs:
    """The inputs :func:`framework.runner.run_scene` builds for ``frame`` (same ego and future motions)."""
    n_poses = len(info.ego_poses)
    ego = np.eye(4) if frame == first or motions is None else motions[frame - max(first, 1)]
    future_end = min(frame + horizon, n_poses - 1)
    future = motions[frame + 1 - max(first, 1): future_end + 1 - max(first, 1)] if motions is not None else None
    return FrameInputs(frame=frame, ego_from_previous=ego,
                       future_ego=future if future is not None and len(future) else np.zeros((0, 4, 4)),
                       lidar=None if lidar is None else lidar.sweep(info.sequence, frame),
                       lidar_is_stand_in=bool(lidar is not None and lidar.is_stand_in))


def collect(settings: RunSettings, registry: Registry | None = None, iou_threshold: float = MATCH_IOU
            ) -> Collected:
    """Run ``settings.detector`` on ``settings.scenes`` and match every frame (module docstring)."""
    registry = registry or build_registry()
    det_spec = registry.get("detector", settings.detector["name"])
    detector = det_spec.build(settings.detector)
    root = KittiTrackingRoot(settings.dataset_root)
    scenes = resolve_scenes(settings.scenes, root)
    lidar = _lidar_source(settings, root, _resolve_lidar(settings.lidar, root, _needs_lidar(det_spec, {})))
    records, pose_sources, n_raw = [], set(), 0
    for sequence, first, end in scenes:
        calibration = read_calibration(root.calib_path(sequence))
        poses = load_ego_poses(root.root, sequence)
        pose_sources.add("raw OXTS" if ego_poses_path(root.root, sequence).parent.name == "oxts"
                         else "poses derived from KITTI OXTS")
        labels = read_tracking_labels(root.label_path(sequence))
        if end > len(poses):
            raise InputError(root.root, f"sequence {sequence:04d} has {len(poses)} ego poses; scene needs frames "
                                        f"up to {end - 1}")
        info = SequenceInfo(sequence, np.arange(first, end), calibration, poses,
                            seed=int(np.random.SeedSequence([settings.seed, sequence]).generate_state(1)[0]))
        detector.start_sequence(info)
        n_poses = len(poses)
        motions = np.stack([info.bev_motion(k - 1, k) for k in range(max(first, 1), n_poses)]) if n_poses > 1 else None
        gt_cols: dict[str, list] = {"frame": [], "track": [], "detected": []}
        det_cols: dict[str, list] = {k: [] for k in ("frame", "xy", "p", "tp", "ign", "dup", "sensor")}
        for frame in tqdm(range(first, end), desc=f"persistence {det_spec.name} scene {sequence:04d}",
                          leave=False, disable=not settings.progress):
            inputs = _frame_inputs(info, frame, first, settings.prediction_frames, motions, lidar)
            batches = _batches(detector.detect(inputs))
            boxes, prob, batch = stack_batches(batches)
            n_raw += len(prob)
            gt = labels.get(frame) or _empty_gt(frame)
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
        scene_motions = (np.stack([info.bev_motion(k - 1, k) for k in range(first + 1, end)])
                         if end - first > 1 else np.zeros((0, 4, 4)))
        records.append(SceneRecords(
            sequence, first, end, scene_motions,
            np.concatenate(gt_cols["frame"]).astype(np.int64), np.concatenate(gt_cols["track"]).astype(np.int64),
            np.concatenate(gt_cols["detected"]).astype(bool),
            np.concatenate(det_cols["frame"]).astype(np.int64), np.concatenate(det_cols["xy"]).reshape(-1, 2),
            np.concatenate(det_cols["p"]), np.concatenate(det_cols["tp"]).astype(bool),
            np.concatenate(det_cols["ign"]).astype(bool), np.concatenate(det_cols["dup"]).astype(bool),
            np.concatenate(det_cols["sensor"]).astype(str),
        ))
    data = {
        "labels": "real: KITTI tracking training label_02",
        "detections": detector.provenance + (" [STAND-IN]" if detector.is_stand_in else ""),
        "ego_motion": "real: " + ", ".join(sorted(pose_sources)),
        "lidar": _lidar_provenance(lidar, settings),
        "stand_ins": [name for name, flag in (("detections", detector.is_stand_in),
                                              ("lidar", lidar is not None and lidar.is_stand_in)) if flag],
    }
    return Collected(det_spec.name, records, data, n_raw)
