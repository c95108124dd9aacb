"""The run: dataset → detector → tracker → written tables → evaluation → ``metrics.json``.

Each arrow carries one typed record (DESIGN §3.7). The runner owns the sequence × frame loop, the
ego motion handed to trackers, timing (only ``Tracker.step`` is timed: ``tracker_fps`` excludes
detection and I/O, and says so), and the provenance of every input.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from framework.errors import InputError
from framework.evaluation.evaluate import SceneData, evaluate_scenes
from framework.evaluation.prepare import EvalParams
from framework.interfaces import Detector, PrioritisingTracker, TileSelectingDetector, Tracker
from framework.io import atomic_write_json, atomic_write_text
from framework.kitti.calib import read_calibration
from framework.kitti.labels import read_tracking_labels
from framework.kitti.layout import KittiTrackingRoot, resolve_scenes
from framework.kitti.poses import ego_poses_path, load_ego_poses
from framework.plugins import Registry, build_registry
from framework.reports.plots import four_panel
from framework.tables import EstimateTable
from framework.types import Detections, FrameInputs, SequenceInfo, TrackEstimates

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RunSettings:
    """The resolved settings of one run (built from the Hydra config by ``run.py``)."""

    detector: dict[str, Any]
    tracker: dict[str, Any]
    dataset_root: Path
    scenes: Any
    eval: EvalParams
    output_dir: Path
    variant: str = ""
    seed: int = 0
    prediction_frames: int = 10
    progress: bool = True
    lidar: str = "auto"  #: auto | real | simulated | none (``dataset.lidar``)
    lidar_cache: Path | None = None  #: where simulated sweeps are cached
    config_hash: str = ""  #: :func:`framework.config.config_hash` of the run's config (the cache key)


def _batches(result: Detections | Sequence[Detections]) -> tuple[Detections, ...]:
    if isinstance(result, Detections):
        return (result,)
    return tuple(result)


@dataclass(frozen=True)
class Scene:
    """One scene's inputs, read once: sequence info (calibration, poses, seed), labels and pose provenance."""

    info: SequenceInfo
    labels: dict
    pose_source: str


def load_scene(root: KittiTrackingRoot, sequence: int, first: int, end: int, seed: int) -> Scene:
    """Read a scene's calibration, ego poses and labels (shared by runs and the persistence analysis)."""
    calibration = read_calibration(root.calib_path(sequence))
    poses = load_ego_poses(root.root, sequence)
    from_oxts = ego_poses_path(root.root, sequence).parent.name == "oxts"
    source = "raw OXTS" if from_oxts else "poses derived from KITTI OXTS"
    labels = read_tracking_labels(root.label_path(sequence))
    if end > len(poses):
        raise InputError(root.root, f"sequence {sequence:04d} has {len(poses)} ego poses; scene needs frames "
                                    f"up to {end - 1}")
    info = SequenceInfo(sequence, np.arange(first, end), calibration, poses,
                        seed=int(np.random.SeedSequence([seed, sequence]).generate_state(1)[0]))
    return Scene(info, labels, source)


def scene_motions(info: SequenceInfo, first: int) -> NDArray | None:
    """``bev_motion(k − 1, k)`` for k = max(first, 1) .. last pose, or None with a single pose."""
    n_poses = len(info.ego_poses)
    return np.stack([info.bev_motion(k - 1, k) for k in range(max(first, 1), n_poses)]) if n_poses > 1 else None


def frame_inputs(info: SequenceInfo, frame: int, first: int, horizon: int, motions: NDArray | None,
                 lidar: Any = None) -> FrameInputs:
    """What a detector and a tracker see at ``frame``: ego motion from the previous frame (identity at
    the scene's first frame), the next ``horizon`` ego motions for prediction, and the sweep."""
    n_poses = len(info.ego_poses)
    ego = np.eye(4) if frame == first or motions is None else motions[frame - max(first, 1)]
    future_end = min(frame + horizon, n_poses - 1)
    future = motions[frame + 1 - max(first, 1): future_end + 1 - max(first, 1)] if motions is not None else None
    return FrameInputs(frame=frame, ego_from_previous=ego,
                       future_ego=future if future is not None and len(future) else np.zeros((0, 4, 4)),
                       lidar=None if lidar is None else lidar.sweep(info.sequence, frame),
                       lidar_is_stand_in=bool(lidar is not None and lidar.is_stand_in))


def run_scene(detector: Detector, tracker: Tracker, info: SequenceInfo, first: int, end: int,
              horizon: int, progress: bool = False, lidar: Any = None
              ) -> tuple[list[TrackEstimates], float, int, float]:
    """Run one scene frame by frame.

    Returns the estimates, the seconds spent in ``Tracker.step``, the number of frames timed and
    the seconds spent detecting (tile selection + ``Detector.detect``) on those frames: the first
    frame of a scene is not timed, because numba compiles (or loads) kernels there.
    """
    detector.start_sequence(info)
    tracker.start_sequence(info)
    motions = scene_motions(info, first)
    estimates = []
    seconds = detect_seconds = 0.0
    frames = range(first, end)
    for frame in tqdm(frames, desc=f"scene {info.sequence:04d}", leave=False, disable=not progress):
        inputs = frame_inputs(info, frame, first, horizon, motions, lidar)
        detect_start = time.perf_counter()
        if isinstance(detector, TileSelectingDetector) and isinstance(tracker, PrioritisingTracker):
            mask = detector.select_tiles(inputs, tracker.detection_priorities())
            if mask is not None:
                inputs = dataclasses.replace(inputs, tile_mask=mask)
        batches = _batches(detector.detect(inputs))
        if frame != first:
            detect_seconds += time.perf_counter() - detect_start
        start = time.perf_counter()
        est = tracker.step(inputs, batches)
        if frame != first:
            seconds += time.perf_counter() - start
        if est.frame != frame:
            raise InputError(None, f"tracker returned estimates for frame {est.frame} at frame {frame}")
        estimates.append(est)
    return estimates, seconds, max(end - first - 1, 0), detect_seconds


def _needs_lidar(det_spec: Any, tracker_values: dict[str, Any]) -> bool:
    return "lidar" in det_spec.requires or tracker_values.get("visibility") == "lidar"


def _resolve_lidar(setting: str, root: KittiTrackingRoot, needed: bool) -> str:
    """``dataset.lidar=auto``: real sweeps when the tree has them, else the simulator when something needs lidar."""
    if setting != "auto":
        return setting
    if (root.root / "training" / "velodyne").is_dir():
        return "real"
    if needed:
        print(f"lidar: no real sweeps under {root.root / 'training' / 'velodyne'}; using the SIMULATED stand-in "
              "(results are marked as such)")
        return "simulated"
    return "none"


def _lidar_source(settings: RunSettings, root: KittiTrackingRoot, setting: str) -> Any:
    """Where ``FrameInputs.lidar`` comes from (``dataset.lidar``), or None without lidar."""
    if setting == "none":
        return None
    if setting not in ("real", "simulated"):
        raise InputError(None, f"dataset.lidar must be auto, real, simulated or none; got {setting!r}")
    from framework.lidar.simulator import SimulatorParams, source_for

    cache = settings.lidar_cache or settings.output_dir / "lidar_cache"
    source = source_for(setting, root.root, cache, SimulatorParams(seed=settings.seed))
    if source.is_stand_in:
        log.warning("lidar: SIMULATED sweeps (stand-in for KITTI tracking lidar), cached in %s", cache)
    return source


def _lidar_provenance(source: Any, settings: RunSettings) -> str:
    if source is None:
        return "none"
    if source.is_stand_in:
        return f"simulated [STAND-IN]: PersistBench HDL-64E simulator, seed {settings.seed}"
    return "real: KITTI velodyne sweeps"


def data_provenance(detector: Detector, pose_sources: set[str], lidar: Any, settings: RunSettings) -> dict[str, Any]:
    """What every input of a run was, with the stand-ins listed (``metrics.json["data"]``)."""
    return {
        "labels": "real: KITTI tracking training label_02",
        "detections": detector.provenance + (" [STAND-IN]" if detector.is_stand_in else ""),
        "ego_motion": "real: " + ", ".join(sorted(pose_sources)),
        "lidar": _lidar_provenance(lidar, settings),
        "stand_ins": [name for name, flag in (("detections", detector.is_stand_in),
                                              ("lidar", lidar is not None and lidar.is_stand_in)) if flag],
    }


def run(settings: RunSettings, registry: Registry | None = None) -> dict[str, Any]:
    """Run the detector and tracker on every scene, write the outputs, evaluate, return the metrics."""
    registry = registry or build_registry()
    det_spec = registry.get("detector", settings.detector["name"])
    trk_spec = registry.get("tracker", settings.tracker["name"])
    detector = det_spec.build(settings.detector)
    tracker = trk_spec.build(settings.tracker)
    root = KittiTrackingRoot(settings.dataset_root)
    scenes = resolve_scenes(settings.scenes, root)
    lidar = _lidar_source(settings, root, _resolve_lidar(settings.lidar, root, _needs_lidar(det_spec,
                                                                                             settings.tracker)))
    out = settings.output_dir
    (out / "estimates").mkdir(parents=True, exist_ok=True)
    (out / "predictions").mkdir(parents=True, exist_ok=True)

    scene_data, tracker_seconds, detector_seconds, frames_done, pose_sources = [], 0.0, 0.0, 0, set()
    for sequence, first, end in tqdm(scenes, desc="scenes", disable=not settings.progress):
        scene = load_scene(root, sequence, first, end, settings.seed)
        info, labels, calibration = scene.info, scene.labels, scene.info.calibration
        pose_sources.add(scene.pose_source)
        estimates, seconds, timed, detect_seconds = run_scene(
            detector, tracker, info, first, end, settings.prediction_frames, settings.progress, lidar)
        tracker_seconds += seconds
        detector_seconds += detect_seconds
        frames_done += timed
        table = EstimateTable.from_estimates(estimates)
        pred = EstimateTable.from_estimates(estimates, horizon=settings.prediction_frames)
        table.to_kitti_text(out / "estimates" / f"{sequence:04d}.txt", calibration)
        pred.to_kitti_text(out / "predictions" / f"{sequence:04d}.txt", calibration)
        # Evaluate what was written, so re-scoring the files gives the same numbers.
        scene_data.append(SceneData(
            sequence, first, end, labels, calibration,
            EstimateTable.read_kitti_text(out / "estimates" / f"{sequence:04d}.txt"),
            EstimateTable.read_kitti_text(out / "predictions" / f"{sequence:04d}.txt") if len(pred) else None,
        ))

    metrics, curves, pred_curves = evaluate_scenes(scene_data, settings.eval)
    data = data_provenance(detector, pose_sources, lidar, settings)
    metrics.update({
        "detector": det_spec.name,
        "tracker": trk_spec.name,
        "variant": settings.variant,
        "config_hash": settings.config_hash,
        "scenes": [[s, a, b] for s, a, b in scenes],
        "tracker_seconds": tracker_seconds,
        "tracker_fps": frames_done / tracker_seconds if tracker_seconds > 0 else float("inf"),
        "detector_ms_per_frame": 1000.0 * detector_seconds / max(frames_done, 1),
        "timing_note": "tracker_fps times Tracker.step only (no detection, I/O or evaluation), first frame of "
                       "each scene excluded (JIT compilation)",
        "data": data,
        "config": {"detector": settings.detector, "tracker": settings.tracker, "eval": settings.eval.__dict__,
                   "dataset_root": str(settings.dataset_root), "lidar": settings.lidar, "seed": settings.seed},
    })
    atomic_write_text(out / "curves.csv", curves.to_csv(index=False))
    atomic_write_text(out / "prediction_curves.csv", pred_curves.to_csv(index=False))
    label = f"{trk_spec.name}{'-' + settings.variant if settings.variant else ''}"
    four_panel({label: (curves, pred_curves)}, out / "four_panel.png",
               title=f"{det_spec.name}: {detector.provenance}")
    atomic_write_json(out / "metrics.json", metrics)
    return metrics
