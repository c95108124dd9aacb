"""The paper's Table I for what we can measure: BEV AP (IoU 0.7) and speed of VoxelJones models.

``python run.py mode=detector_table`` writes ``results/detector_table.md`` / ``.csv``. Each model is
measured on two sets, and each row says which:

* every embedded **real** KITTI object frame (eight: 000000–000005, 000050, 000134; all are in
  BT630's training split, so for BT630 this checks the port, not generalisation; only a handful of
  cars are scored). The row says which frames are cut to the camera's field of view, read from
  the points (:func:`.check.sweep_coverage`; 000134 is);
* **held-out simulated** frames: every ``step``-th frame of tracking scenes 0–9 with simulated
  lidar (a stand-in; our model is trained on scenes 10–20 only, so these are unseen by it).

AP is the 40-point interpolated BEV AP at IoU 0.7 with KITTI's easy/moderate/hard rules
(:mod:`framework.evaluation.bev_ap`); frames per second time ``Detector.detect`` on this CPU
(one process, numba threads as configured), GPU: no. The paper's row is the KITTI *test* set.
"""

from __future__ import annotations

import io
import time
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pandas as pd

from framework.api import Boxes, Calibration, FrameInputs, GroundTruth, SequenceInfo
from framework.evaluation.bev_ap import bev_average_precision, frame_from_labels
from framework.io import atomic_write_text
from framework.kitti.calib import read_calibration
from framework.kitti.labels import read_tracking_labels
from framework.kitti.layout import KittiTrackingRoot
from framework.kitti.lidar import read_velodyne
from framework.lidar.cache import LidarCache
from framework.lidar.objects import object_paths, read_object_calibration
from framework.lidar.simulator import SimulatorParams
from plugins.detectors.voxeljones.check import (
    CUT_TO_CAMERA,
    TRAINVAL_SPLIT,
    object_frame_indices,
    read_object_frame_labels,
    sweep_coverage,
)
from plugins.detectors.voxeljones.detector import VoxelJones, VoxelJonesParams

PAPER_ROW = {"model": "VoxelJones (paper)", "data": "KITTI object test set (real)", "frames": "",
             "ap_easy": 65.3, "ap_moderate": 54.5, "ap_hard": 49.9, "fps": 6.0, "gpu": "N"}
#: The detector's own region (its check tiles span x ∈ [3, 51) m); cars beyond are not charged.
VIEW = (3.0, 51.0, 48.0)


def _object_gt(path: Path) -> GroundTruth:
    rows = read_object_frame_labels(path)
    codes = {"Car": 0, "Van": 1}
    category = np.array([codes.get(t, 7) for t in rows["type"]], dtype=np.int8)
    n = len(category)
    height = rows["height_px"]
    bbox = np.column_stack([np.zeros(n), np.zeros(n), np.zeros(n), height])
    return GroundTruth(0, np.arange(n), category, rows["truncated"], rows["occluded"], bbox, Boxes(rows["bev"]))


def real_object_frames(object_root: Path, indices: Iterable[int] = range(6)
                       ) -> list[tuple[GroundTruth, FrameInputs, Calibration]]:
    """The real KITTI object frames ``indices`` that exist, with their labels and calibration.

    The default is the original six, 000000–000005 (callers whose measured figures rest on them);
    pass :func:`.check.object_frame_indices` for every frame of the tree.
    """
    items = []
    for index in indices:
        paths = object_paths(object_root, index)
        if paths["velodyne"].is_file():
            items.append((_object_gt(paths["label"]),
                          FrameInputs(index, np.eye(4), np.zeros((0, 4, 4)), read_velodyne(paths["velodyne"])),
                          read_object_calibration(object_root, index)))
    return items


def object_set_label(items: list[tuple[GroundTruth, FrameInputs, Calibration]]) -> str:
    """The ``data`` cell of the real-frame row: how many frames, the training split, which are cut to the camera."""
    indices = [inputs.frame for _, inputs, _ in items]
    try:
        with np.load(TRAINVAL_SPLIT) as split:
            train = {int(i) for i in split["train"]}
    except (OSError, KeyError):
        train = set()
    n_train = sum(i in train for i in indices)
    split_note = "all in BT630's training split" if n_train == len(indices) else \
        f"{n_train} of {len(indices)} in BT630's training split"
    cut = [f"{inputs.frame:06d}" for _, inputs, _ in items if sweep_coverage(inputs.lidar)[0] == CUT_TO_CAMERA]
    cut_note = f"; {', '.join(cut)} {CUT_TO_CAMERA}" if cut else ""
    return f"{len(indices)} real KITTI object frames ({split_note}{cut_note})"


def write_detector_table(results_dir: Path, object_root: Path, tracking_root: Path, models: dict[str, str],
                         step: int = 25, cache_dir: Path | None = None) -> pd.DataFrame:
    """Measure every model on both sets and write ``detector_table.md`` / ``.csv``."""
    rows = []
    tree = KittiTrackingRoot(tracking_root)
    cache = LidarCache(cache_dir or results_dir / "cache" / "lidar", SimulatorParams())
    for label, model in models.items():
        detector = VoxelJones(VoxelJonesParams(model=model))
        # Real object frames: one calibration per frame.
        real = []
        items = real_object_frames(object_root, object_frame_indices(object_root))
        for gt, inputs, calibration in items:
            detector.set_calibration(calibration)
            start = time.perf_counter()
            det = detector.detect(inputs)
            real.append((frame_from_labels(gt, det.boxes.bev, det.score, VIEW), time.perf_counter() - start))
        ap = bev_average_precision([f for f, _ in real])
        rows.append({"model": label, "data": object_set_label(items),
                     "frames": len(real), "ap_easy": 100 * ap["easy"], "ap_moderate": 100 * ap["moderate"],
                     "ap_hard": 100 * ap["hard"], "fps": len(real) / sum(t for _, t in real[1:] or real),
                     "gpu": "N"})
        # Held-out simulated tracking frames of scenes 0-9.
        items = []
        for sequence in range(10):
            calibration = read_calibration(tree.calib_path(sequence))
            labels = read_tracking_labels(tree.label_path(sequence))
            for frame in range(0, len(labels), step):
                items.append((sequence, frame, calibration, labels[frame]))
        frames, seconds = [], 0.0
        for sequence, frame, calibration, gt in items:
            detector.start_sequence(SequenceInfo(sequence, np.array([frame]), calibration, np.eye(4)[None]))
            inputs = FrameInputs(frame, np.eye(4), np.zeros((0, 4, 4)), cache.sweep(tree.root, sequence, frame), True)
            start = time.perf_counter()
            det = detector.detect(inputs)
            seconds += time.perf_counter() - start
            frames.append(frame_from_labels(gt, det.boxes.bev, det.score, VIEW))
        ap = bev_average_precision(frames)
        rows.append({"model": label, "data": f"simulated lidar [STAND-IN], scenes 0-9 every {step}th frame",
                     "frames": len(frames), "ap_easy": 100 * ap["easy"], "ap_moderate": 100 * ap["moderate"],
                     "ap_hard": 100 * ap["hard"], "fps": len(frames) / seconds, "gpu": "N"})
    table = pd.DataFrame([*rows, PAPER_ROW])
    buffer = io.StringIO()
    table.to_csv(buffer, index=False)
    atomic_write_text(results_dir / "detector_table.csv", buffer.getvalue())
    lines = ["# Detector table (paper Table I): BEV AP at IoU 0.7, KITTI easy / moderate / hard", "",
             "AP: 40-point interpolated; cars outside the detector's region (x 3-51 m) are not charged. fps: "
             "Detector.detect on this CPU (2 cores), GPU none. The paper's row is the KITTI test set.", "",
             "| model | data | frames | AP easy | AP moderate | AP hard | fps | GPU |",
             "|---|---|---|---|---|---|---|---|"]
    for r in table.to_dict("records"):
        lines.append(f"| {r['model']} | {r['data']} | {r['frames']} | {r['ap_easy']:.1f} | {r['ap_moderate']:.1f} | "
                     f"{r['ap_hard']:.1f} | {r['fps']:.1f} | {r['gpu']} |")
    atomic_write_text(results_dir / "detector_table.md", "\n".join(lines) + "\n")
    return table
