"""The detector check on the embedded real KITTI object frames (``mode=detector_check``).

Why this check: the object frames under ``data/kitti_object`` (eight: 000000–000005, 000050 and
000134) are real lidar sweeps with per-frame labels, the most direct real test of a lidar
detector (the real tracking sweeps of scene 0 are 154 frames of one drive). It runs on every frame
of the tree and reports, for any detector that takes ``FrameInputs.lidar``:

* ``recall_iou50`` / ``recall_iou70``: BEV IoU recall of labelled Cars that KITTI scores as
  "hard" (truncation ≤ 0.5, occlusion ≤ 2, image box height ≥ 25 px) and whose centre lies in the
  detector's region (its check tiles when it exposes ``check_tiles``, else the tracker's), with
  one-to-one greedy matching in descending detection score;
* ``false_positives``: detections with probability above the tracker's reporting threshold
  (0.1) matching no labelled Car or Van (any difficulty, anywhere) at BEV IoU ≥ 0.3, per frame
  and in total;
* heading agreement of the IoU ≥ 0.5 matches, modulo 2π and modulo π (within 0.5 rad);
* ``ms_per_frame``: wall time of ``detect`` after one warm-up call (numba compilation excluded),
  with the numba thread count it ran on;
* which frames lie in BT630's training split (``data/voxeljones/trainvalsplit.npz``): a detector
  trained on a frame is not tested by it, and the check says so instead of hiding it;
* each frame's **coverage**, read from its points (:func:`sweep_coverage`): a sweep with no point
  beyond |azimuth| 50° was cut to the camera's field of view (000134: its source kept only the
  points inside the image, |azimuth| ≤ 41°), so a detector finds nothing outside the image there
  by construction; the others are full 360° sweeps.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from framework.api import Boxes, Detections, Detector, FrameInputs, InputError, SequenceInfo, wrap_angle
from framework.geometry.bev import camera_to_bev
from framework.geometry.grid import GridSpec, check_tiles
from framework.geometry.iou import bev_iou_matrix
from framework.io import atomic_write_json
from framework.kitti.lidar import read_velodyne
from framework.kitti.parsing import read_text, split_lines
from framework.lidar.objects import OBJECT_COLUMNS, object_paths, read_object_calibration
from plugins.detectors.voxeljones.model import MODEL_DIR

#: The tracker's reporting threshold on detection probability (false positives count above it).
REPORT_PROBABILITY = 0.1
#: IoU at which a detection explains a labelled Car or Van (not a false positive).
FP_IOU = 0.3
#: Heading agreement tolerance [rad].
HEADING_TOLERANCE = 0.5
#: KITTI "hard" limits (object benchmark): truncation, occlusion level, image box height [px].
HARD_TRUNCATION, HARD_OCCLUSION, HARD_HEIGHT = 0.5, 2, 25.0
TRAINVAL_SPLIT = MODEL_DIR / "trainvalsplit.npz"
#: A sweep with no point beyond this |azimuth| [deg] was cut to the camera's field of view (KITTI's
#: colour camera sees |azimuth| ≲ 41°; a front-half sweep reaches 90°, a full one 180°).
CAMERA_CUT_AZIMUTH = 50.0
#: Beyond this |azimuth| [deg] a sweep counts as full (a front half stops at 90°).
FULL_SWEEP_AZIMUTH = 95.0
CUT_TO_CAMERA = "cut to the camera's field of view"
COVERAGE_RULE = (f"max |azimuth| of the velodyne points: <= {CAMERA_CUT_AZIMUTH:g} deg: {CUT_TO_CAMERA}; "
                 f"<= {FULL_SWEEP_AZIMUTH:g} deg: front half; else full sweep")


def sweep_coverage(points: NDArray) -> tuple[str, float]:
    """(coverage, max |azimuth| in degrees) of a velodyne sweep ``(M, ≥2)`` (:data:`COVERAGE_RULE`)."""
    pts = np.asarray(points)
    widest = float(np.degrees(np.abs(np.arctan2(pts[:, 1], pts[:, 0]))).max()) if len(pts) else 0.0
    if widest <= CAMERA_CUT_AZIMUTH:
        return CUT_TO_CAMERA, widest
    return ("front half" if widest <= FULL_SWEEP_AZIMUTH else "full sweep"), widest


def read_object_frame_labels(path: Path) -> dict[str, NDArray]:
    """All non-DontCare rows of a ``label_2`` file: type, truncation, occlusion, bbox height, BEV boxes."""
    lines = split_lines(path, read_text(path), (15, 16), OBJECT_COLUMNS,
                        "15 space-separated label_2 columns", allow_empty=True)
    names = np.asarray(lines.strings(0), dtype=str)
    numbers = lines.floats(range(1, 15))
    keep = names != "DontCare"
    names, numbers = names[keep], numbers[keep]
    boxes = camera_to_bev(numbers[:, 7:10], numbers[:, 10:13], numbers[:, 13])
    return {"type": names, "truncated": numbers[:, 0], "occluded": numbers[:, 1].astype(np.int64),
            "height_px": numbers[:, 6] - numbers[:, 4], "bev": boxes.bev}


def greedy_match(iou: NDArray, threshold: float) -> list[tuple[int, int]]:
    """One-to-one (detection, label) pairs with IoU ≥ threshold; rows (detections) in descending score order."""
    used: set[int] = set()
    pairs = []
    for d in range(iou.shape[0]):
        best, best_iou = -1, threshold
        for g in range(iou.shape[1]):
            if g not in used and iou[d, g] >= best_iou:
                best, best_iou = g, iou[d, g]
        if best >= 0:
            used.add(best)
            pairs.append((d, best))
    return pairs


def _merge(batches: list[Detections], frame: int) -> Detections:
    """One batch from a multi-sensor detector's batches (the check scores them together)."""
    if not batches:
        return Detections.empty(frame)
    return Detections(frame, Boxes(np.concatenate([b.boxes.bev for b in batches])),
                      np.concatenate([b.score for b in batches]), np.concatenate([b.probability for b in batches]),
                      np.concatenate([b.covariance for b in batches]), batches[0].sensor)


def _build(detector: str | Detector) -> tuple[Detector, str]:
    if isinstance(detector, Detector):
        return detector, type(detector).__name__.lower()
    from framework.plugins import build_registry  # lazily: the registry imports every plugin

    return build_registry().get("detector", detector).build({}), detector


def coverage_note(per_frame: list[dict[str, Any]]) -> str:
    """One line naming the frames of each coverage, e.g. ``000134: cut to the camera's field of view (…); …``."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for f in per_frame:
        groups.setdefault(f["coverage"], []).append(f)
    parts = []
    for coverage, frames in sorted(groups.items(), key=lambda item: item[0] != CUT_TO_CAMERA):
        names = ", ".join(f"{f['frame']:06d}" for f in frames)
        widest = max(f["max_abs_azimuth_deg"] for f in frames)
        parts.append(f"{names}: {coverage} (max |azimuth| {widest:.1f} deg)")
    return "; ".join(parts)


def object_frame_indices(object_root: str | Path) -> list[int]:
    """Every frame index with a velodyne ``.bin`` in the KITTI object tree ``object_root``, ascending."""
    folder = Path(object_root) / "training" / "velodyne"
    frames = sorted(int(p.stem) for p in folder.glob("*.bin") if p.stem.isdigit())
    if not frames:
        raise InputError(folder, "no velodyne .bin frames found (expected a KITTI object tree)")
    return frames


def _train_split() -> set[int]:
    try:
        with np.load(TRAINVAL_SPLIT) as split:
            return {int(i) for i in split["train"]}
    except (OSError, KeyError):
        return set()


def detector_check(detector: str | Detector, object_root: str | Path, out_dir: str | Path) -> dict[str, Any]:
    """Run ``detector`` on every frame of the KITTI object tree ``object_root``; write ``detector_check.json``.

    Returns the written dictionary.
    """
    det, name = _build(detector)
    root = Path(object_root)
    frames = object_frame_indices(root)
    region = getattr(det, "check_tiles", None)
    grid = getattr(det, "grid", GridSpec())
    if region is None:
        region = check_tiles(grid)
    train = _train_split()
    per_frame = []
    totals = {"hard": 0, "m50": 0, "m70": 0, "fp": 0, "heading2pi": 0, "headingpi": 0, "matched": 0}
    times = []
    warm = False
    for index in frames:
        paths = object_paths(root, index)
        calibration = read_object_calibration(root, index)
        det.start_sequence(SequenceInfo(sequence=index, frames=np.array([index]), calibration=calibration,
                                        ego_poses=np.tile(np.eye(4), (index + 1, 1, 1))))
        inputs = FrameInputs(frame=index, ego_from_previous=np.eye(4), future_ego=np.zeros((0, 4, 4)),
                             lidar=read_velodyne(paths["velodyne"]))
        coverage, widest = sweep_coverage(inputs.lidar)
        if not warm:
            det.detect(inputs)  # compile / load once, outside the timing
            warm = True
        t0 = time.perf_counter()
        result = det.detect(inputs)
        times.append(time.perf_counter() - t0)
        batch = result if isinstance(result, Detections) else _merge(list(result), index)
        scored = _score_frame(batch, read_object_frame_labels(paths["label"]), grid, region, totals)
        entry = {"frame": index, "in_bt630_train_split": index in train, "coverage": coverage,
                 "max_abs_azimuth_deg": round(widest, 2), **scored, "ms": 1000 * times[-1]}
        per_frame.append({k: entry[k] for k in _FRAME_KEYS})
    report = _report(name, det, root, frames, train, totals, per_frame, times)
    atomic_write_json(Path(out_dir) / "detector_check.json", report)
    return report


#: The keys of a frame's entry in the report, in their order in the json.
_FRAME_KEYS = ("frame", "in_bt630_train_split", "coverage", "max_abs_azimuth_deg", "hard_cars", "matched_iou50",
               "matched_iou70", "false_positives", "detections", "ms", "heading_errors_rad", "matches")


def _score_frame(batch: Detections, labels: dict[str, NDArray], grid: GridSpec, region: NDArray[np.bool_],
                 totals: dict[str, int]) -> dict[str, Any]:
    """One frame's matches against its hard cars and its false positives; adds its counts to ``totals``."""
    bev = labels["bev"]
    tiles = grid.tile_of(bev[:, :2])
    inside = grid.inside(tiles)
    in_region = np.zeros(len(bev), dtype=bool)
    in_region[inside] = region[tiles[inside, 0], tiles[inside, 1]]
    hard = ((labels["type"] == "Car") & (labels["truncated"] <= HARD_TRUNCATION)
            & (labels["occluded"] <= HARD_OCCLUSION) & (labels["height_px"] >= HARD_HEIGHT) & in_region)
    order = np.argsort(-batch.score, kind="stable")
    dets = batch.boxes.bev[order]
    prob = batch.probability[order]
    gt = bev[hard]
    iou = bev_iou_matrix(dets, gt) if len(dets) and len(gt) else np.zeros((len(dets), len(gt)))
    m50, m70 = greedy_match(iou, 0.5), greedy_match(iou, 0.7)
    vehicles = bev[np.isin(labels["type"], ["Car", "Van"])]
    iou_v = bev_iou_matrix(dets, vehicles) if len(dets) and len(vehicles) else np.zeros((len(dets), 0))
    explained = iou_v.max(axis=1) >= FP_IOU if iou_v.shape[1] else np.zeros(len(dets), dtype=bool)
    fp = int(((prob > REPORT_PROBABILITY) & ~explained).sum())
    headings = []
    for d, g in m50:
        diff = float(wrap_angle(dets[d, 2] - gt[g, 2]))
        headings.append(diff)
        totals["heading2pi"] += abs(diff) < HEADING_TOLERANCE
        totals["headingpi"] += abs(float(wrap_angle(2 * diff)) / 2) < HEADING_TOLERANCE
    totals["matched"] += len(m50)
    totals["hard"] += int(hard.sum())
    totals["m50"] += len(m50)
    totals["m70"] += len(m70)
    totals["fp"] += fp
    return {"hard_cars": int(hard.sum()), "matched_iou50": len(m50), "matched_iou70": len(m70),
            "false_positives": fp, "detections": len(dets), "heading_errors_rad": headings,
            "matches": [{"detection": dets[d].tolist(), "label": gt[g].tolist(), "iou": float(iou[d, g]),
                         "probability": float(prob[d])} for d, g in m50]}


def _report(name: str, det: Detector, root: Path, frames: list[int], train: set[int] | frozenset[int],
            totals: dict[str, int], per_frame: list[dict[str, Any]], times: list[float]) -> dict[str, Any]:
    """The report of the check: the totals over ``per_frame``, the rules they follow, and the frames."""
    matched = max(totals["matched"], 1)
    return {
        "detector": name,
        "provenance": getattr(det, "provenance", ""),
        "object_root": str(root),
        "frames": frames,
        "hard_cars": totals["hard"],
        "recall_iou50": totals["m50"] / totals["hard"] if totals["hard"] else None,
        "recall_iou70": totals["m70"] / totals["hard"] if totals["hard"] else None,
        "false_positives": totals["fp"],
        "false_positives_per_frame": [f["false_positives"] for f in per_frame],
        "false_positive_rule": f"probability > {REPORT_PROBABILITY}, BEV IoU < {FP_IOU} with every Car/Van",
        "heading_agree_mod_2pi": totals["heading2pi"] / matched if totals["matched"] else None,
        "heading_agree_mod_pi": totals["headingpi"] / matched if totals["matched"] else None,
        "heading_tolerance_rad": HEADING_TOLERANCE,
        "ms_per_frame": 1000 * float(np.mean(times)),
        "ms_per_frame_max": 1000 * float(np.max(times)),
        "numba_threads": numba.get_num_threads(),
        "frames_in_bt630_train_split": [f for f in frames if f in train],
        "frames_cut_to_camera_view": [f["frame"] for f in per_frame if f["coverage"] == CUT_TO_CAMERA],
        "coverage": coverage_note(per_frame),
        "coverage_rule": COVERAGE_RULE,
        "hard_rule": f"Car, truncation <= {HARD_TRUNCATION}, occlusion <= {HARD_OCCLUSION}, "
                     f"bbox height >= {HARD_HEIGHT} px, centre in the detector's check tiles",
        "per_frame": per_frame,
    }
