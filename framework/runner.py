"""The run: dataset → detector → tracker → written tables → evaluation → ``metrics.json``.

Each arrow carries one typed record (DESIGN §3.7). The runner owns the sequence × frame loop, the
ego motion handed to trackers, timing (only ``Tracker.step`` is timed: ``tracker_fps`` excludes
detection and I/O, and says so), and the provenance of every input.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from framework.api import Detector, Tracker
from framework.detection_cache import DetectionCache, scene_key
from framework.errors import ConfigError, InputError
from framework.estimates import EstimateTable
from framework.evaluation.evaluate import SceneData, evaluate_scenes
from framework.evaluation.metrics.base import MetricSpec
from framework.evaluation.prepare import EvalParams
from framework.io import atomic_write_json, atomic_write_text
from framework.kitti.calib import read_calibration
from framework.kitti.labels import read_tracking_labels
from framework.kitti.layout import KittiTrackingRoot, resolve_scenes
from framework.kitti.poses import ego_poses_path, load_ego_poses
from framework.plugin_checks import (  # noqa: F401  (detection_batches, checked_batches: re-exported)
    checked_batches,
    checked_estimates,
    detection_batches,
    plugin_fault,
)
from framework.plugins import PluginSpec, Registry, build_registry
from framework.probability_cuts import ProbabilityCuts
from framework.progress import RunProgress
from framework.provenance import data_provenance
from framework.scene_loop import frame_inputs, run_scene, scene_motions  # noqa: F401  (re-exported)
from framework.timing import CompileClock, StartupClock, Stopwatch
from framework.types import SequenceInfo, TrackEstimates
from framework.warmup import EvaluationWarmup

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
    detection_cache: Path | None = None  #: where cacheable detectors' scenes are stored (None: never)
    config_hash: str = ""  #: :func:`framework.config.config_hash` of the run's config (the cache key)
    row: str = ""  #: the experiment row (``conf/row/<name>.yaml``) this run is, if any: a label, not part of the key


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


def needs_lidar(det_spec: PluginSpec, det_values: Mapping[str, Any], trk_spec: PluginSpec | None = None,
                trk_values: Mapping[str, Any] | None = None) -> bool:
    """Whether the detector or the tracker reads lidar sweeps, as each says from its own settings.

    Each plugin answers through :meth:`framework.plugins.PluginSpec.requires` with its params
    built from its config values; the runner knows no plugin's keys (a tracker's ``visibility``
    is PDFMHT's business). ``trk_spec`` is None where there is no tracker (the persistence
    analysis runs the detector alone).
    """
    configured = [(det_spec, det_values)] + ([(trk_spec, trk_values or {})] if trk_spec is not None else [])
    return any("lidar" in spec.requires(spec.make_params(values)) for spec, values in configured)


def lidar_for(settings: RunSettings, root: KittiTrackingRoot, scenes: list[tuple[int, int, int]],
              needed: bool) -> Any:
    """The run's lidar source (``dataset.lidar``), resolved per scene; None when no scene has lidar.

    ``auto`` takes real sweeps only for a scene whose folder has every frame's sweep, else the
    simulator when something needs lidar, else none (:func:`framework.lidar.sources.source_for`).
    """
    if settings.lidar not in ("auto", "real", "simulated", "none"):
        raise ConfigError(f"dataset.lidar must be auto, real, simulated or none; got {settings.lidar!r}")
    from framework.lidar.simulator import SimulatorParams
    from framework.lidar.sources import source_for

    cache = settings.lidar_cache or settings.output_dir / "lidar_cache"
    source = source_for(settings.lidar, root.root, cache, SimulatorParams(seed=settings.seed), needed=needed,
                        scenes=scenes)
    kinds = {source.kind(sequence) for sequence, _, _ in scenes}
    if kinds == {"none"}:
        return None
    if "simulated" in kinds:
        log.warning("lidar: SIMULATED sweeps (stand-in for KITTI tracking lidar) for scene(s) %s, cached in %s",
                    ", ".join(f"{s:04d}" for s, _, _ in scenes if source.kind(s) == "simulated"), cache)
    return source


@dataclass(frozen=True)
class RunPlan:
    """What a run will do, resolved before any work: plugins, scenes, lidar per scene, identity.

    ``identity`` is everything but the input files' contents that decides the numbers (config
    hash, code, lidar source per scene); with the input ledger of a finished run it makes the
    cache key (:func:`cached_result`).
    """

    settings: RunSettings
    det_spec: Any
    trk_spec: Any
    root: KittiTrackingRoot
    scenes: list[tuple[int, int, int]]
    lidar: Any
    identity: dict[str, Any]
    metrics: tuple[MetricSpec, ...] | None = None  #: what is scored; None: every installed metric


def plan_run(settings: RunSettings, registry: Registry | None = None,
             metrics: Sequence[MetricSpec] | None = None) -> RunPlan:
    """Resolve plugins (their values validated), scenes and lidar sources; nothing is read or written.

    ``metrics``: the metrics the run writes (e.g. :func:`framework.evaluation.metrics.registry.metric_registry`
    of a test's plugin manager); None scores with every installed metric.
    """
    from framework.identity import code_identity
    from framework.plugins import make_plugin_manager

    registry = registry or build_registry()
    det_spec = registry.get("detector", settings.detector["name"])
    trk_spec = registry.get("tracker", settings.tracker["name"])
    from framework.validation import validate_plugin_config

    validate_plugin_config(det_spec, settings.detector, "detector")
    validate_plugin_config(trk_spec, settings.tracker, "tracker")
    root = KittiTrackingRoot(settings.dataset_root)
    scenes = resolve_scenes(settings.scenes, root)
    lidar = lidar_for(settings, root, scenes, needs_lidar(det_spec, settings.detector, trk_spec, settings.tracker))
    identity = {
        "config_hash": settings.config_hash,
        "code": code_identity(make_plugin_manager().get_plugins()),
        "lidar_per_scene": {f"{s:04d}": (lidar.kind(s) if lidar is not None else "none") for s, _, _ in scenes},
    }
    return RunPlan(settings, det_spec, trk_spec, root, scenes, lidar, identity,
                   None if metrics is None else tuple(metrics))


def cached_result(plan: RunPlan) -> tuple[dict[str, Any] | None, str]:
    """The finished run's metrics when its directory holds a result with the same cache key, and why not.

    Same key = same config hash, same code identity, same lidar source per scene, and every input
    file the run read (``metrics.json["inputs"]["files"]``) still has the recorded sha256.
    """
    import json

    from framework.inputs import changed_inputs

    path = plan.settings.output_dir / "metrics.json"
    if not path.is_file():
        return None, "no finished run"
    try:
        metrics = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None, f"{path} is unreadable"
    if not isinstance(metrics, dict) or not isinstance(metrics.get("inputs"), dict):
        return None, f"{path} is not a PersistBench result"
    stored = metrics.get("identity")
    if stored != json.loads(json.dumps(plan.identity, default=str)):
        if not isinstance(stored, dict):
            return None, "no cache key"
        differs = sorted(k for k in set(stored) | set(plan.identity) if stored.get(k) != plan.identity.get(k))
        return None, f"{', '.join(differs)} changed"
    files = metrics["inputs"].get("files")
    if not isinstance(files, dict):
        return None, "no input digests"
    changed = changed_inputs(files)
    if changed:
        return None, f"{len(changed)} input file(s) changed, e.g. {changed[0]}"
    return metrics, "same config, code and inputs"


def run(settings: RunSettings, registry: Registry | None = None) -> dict[str, Any]:
    """Run the detector and tracker on every scene, write the outputs, evaluate, return the metrics."""
    return execute(plan_run(settings, registry))


def execute(plan: RunPlan) -> dict[str, Any]:
    """Run a planned run; its results appear in the output directory only once all are written."""
    from framework.inputs import digest_of, recording
    from framework.run_dir import StagedRun

    staged = StagedRun(plan.settings.output_dir)
    stage = staged.open()
    try:
        with recording(exclude=(stage,)) as ledger, CompileClock().installed() as clock:
            metrics = _run_into(plan, stage, ledger, clock)
            files = ledger.finish()
            derived = sorted(ledger.derived & set(files))
        metrics["inputs"] = {"files": files, "n_files": len(files), "sha256": digest_of(files), "derived": derived,
                             "note": "sha256 of every file the run read; a rerun is cached only if the config "
                                     "hash, the code identity, the lidar source per scene and every one of these "
                                     "files are unchanged"}
        user_files = {path: digest for path, digest in files.items() if path not in derived}
        metrics["data"] = data_provenance(metrics.pop("_detector"), metrics.pop("_pose_sources"), plan.lidar,
                                          plan.settings, plan.scenes, plan.det_spec, user_files)
        atomic_write_json(stage / "metrics.json", metrics)
        staged.commit()
    except BaseException:
        staged.discard()
        raise
    return metrics


class _FloorDetector:
    """The run's detector and, built on the first cache miss, the same detector with its probability
    cutoffs at the floor (the one whose detections a cache entry holds)."""

    def __init__(self, configured: Detector, spec: PluginSpec, settings: Mapping[str, Any]) -> None:
        self.configured = configured
        self.cuts = ProbabilityCuts.of(configured.probability_cutoffs())
        self.spec = spec
        #: The settings that name the cache entry: the run's, with every cutoff at the floor.
        self.settings = self.cuts.floor_settings(settings) if self.cuts.cuts else dict(settings)
        self._floor: Detector | None = None if self.cuts.active else configured

    def floor(self) -> Detector:
        if self._floor is None:
            self._floor = self.spec.build(self.settings)
        return self._floor


def _run_scene_with_cache(cache: DetectionCache, plan: RunPlan, ledger: Any, detector: _FloorDetector, tracker: Tracker,
                          info: SequenceInfo, watches: tuple[Stopwatch, Stopwatch],
                          progress: RunProgress | bool = False,
                          ) -> tuple[list[TrackEstimates], int, float | None]:
    """:func:`run_scene` with the detections read from, or written to, ``cache``.

    Returns the estimates, the frames timed and, when the scene came from the cache, the detector seconds
    measured when it was computed (None when computed now). The files the entry's computation read are
    put back into this run's input ledger, so the run's inputs (and its own cache key) are the same either
    way; when only the detector read lidar, the sweeps are not even loaded.

    The entry holds the detections with the detector's probability cutoffs at their floor, and this run's
    cuts are applied on the way to the tracker (:mod:`framework.probability_cuts`).
    """
    settings = plan.settings
    sequence, first, end = info.sequence, int(info.frames[0]), int(info.frames[-1]) + 1
    cuts = detector.cuts
    parts = {"code": plan.identity.get("code"), "detector": plan.det_spec.name, "settings": detector.settings,
             "dataset_root": str(settings.dataset_root), "scene": [sequence, first, end], "seed": info.seed,
             "lidar": plan.identity.get("lidar_per_scene", {}).get(f"{sequence:04d}"),
             "horizon": settings.prediction_frames}
    key = scene_key(parts, ledger.files)
    common = {"progress": progress, "tracker_watch": watches[0], "detector_watch": watches[1],
              "detector_name": plan.det_spec.name, "tracker_name": plan.trk_spec.name}
    with cache.locked(key):
        hit = cache.load(key, end - first)
        if hit is not None:
            ledger.replay(hit.files, hit.derived)
            tracker_lidar = needs_lidar(plan.trk_spec, settings.tracker)
            batches = [cuts.apply(frame) for frame in hit.batches] if cuts.active else hit.batches
            estimates, timed = run_scene(detector.configured, tracker, info, first, end, settings.prediction_frames,
                                         lidar=plan.lidar if tracker_lidar else None, cached=batches, **common)
            return estimates, timed, hit.seconds
        before, collect, seconds = dict(ledger.files), [], watches[1].seconds
        estimates, timed = run_scene(detector.floor(), tracker, info, first, end, settings.prediction_frames,
                                     lidar=plan.lidar, collect=collect, cut=cuts.apply if cuts.active else None,
                                     **common)
        read = ledger.digests_since(before)
        cache.store(key, collect, read, sorted(ledger.derived & set(read)), watches[1].seconds - seconds)
    return estimates, timed, None


def _run_into(plan: RunPlan, out: Path, ledger: Any, clock: CompileClock) -> dict[str, Any]:
    settings, det_spec, trk_spec = plan.settings, plan.det_spec, plan.trk_spec
    warmup = EvaluationWarmup.start()  # the evaluation's kernels compile on the other core meanwhile
    detector = det_spec.build(settings.detector)
    tracker = trk_spec.build(settings.tracker)
    root, scenes, lidar = plan.root, plan.scenes, plan.lidar
    (out / "estimates").mkdir(parents=True, exist_ok=True)
    (out / "predictions").mkdir(parents=True, exist_ok=True)

    scene_data, frames_done, pose_sources = [], 0, set()
    tracker_watch, detector_watch = Stopwatch(clock), Stopwatch(clock)
    cache = DetectionCache(settings.detection_cache) if settings.detection_cache and detector.cacheable else None
    floor = _FloorDetector(detector, det_spec, settings.detector) if cache is not None else None
    cache_use, cached_seconds = {"computed": 0, "from_cache": 0}, 0.0
    for sequence, first, end in (progress := RunProgress(scenes, settings.progress)).scenes():  # one bar a run
        scene = load_scene(root, sequence, first, end, settings.seed)
        info, labels, calibration = scene.info, scene.labels, scene.info.calibration
        pose_sources.add(scene.pose_source)
        if cache is None:
            estimates, timed = run_scene(detector, tracker, info, first, end, settings.prediction_frames,
                                         progress, lidar, tracker_watch, detector_watch,
                                         detector_name=det_spec.name, tracker_name=trk_spec.name)
        else:
            assert floor is not None
            estimates, timed, seconds = _run_scene_with_cache(cache, plan, ledger, floor, tracker, info,
                                                              (tracker_watch, detector_watch), progress)
            cache_use["from_cache" if seconds is not None else "computed"] += 1
            cached_seconds += seconds or 0.0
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

    warmup.wait()
    eval_watch = Stopwatch(clock)
    with eval_watch.timing():
        metrics, curves, pred_curves = evaluate_scenes(scene_data, settings.eval, metrics=plan.metrics)
    tracker_seconds = tracker_watch.seconds
    metrics.update({
        "detector": det_spec.name,
        "tracker": trk_spec.name,
        "variant": settings.variant,
        "row": settings.row,
        "config_hash": settings.config_hash,
        "identity": plan.identity,
        "scenes": [[s, a, b] for s, a, b in scenes],
        "tracker_seconds": tracker_seconds,
        "tracker_fps": frames_done / tracker_seconds if tracker_seconds > 0 else float("inf"),
        # Scenes served from the detection cache count with the detector time measured when they were computed.
        "detector_ms_per_frame": 1000.0 * (detector_watch.seconds + cached_seconds) / max(frames_done, 1),
        "detection_cache": cache_use if cache is not None else None,
        "compile_seconds": clock.seconds,
        "compilations": clock.compilations,
        "evaluation_seconds": eval_watch.seconds,
        "startup_seconds": StartupClock.take(),
        "timing_note": "tracker_fps times Tracker.step only (no detection, I/O or evaluation), first frame of "
                       "each scene excluded; numba compilation is measured apart (compile_seconds, every "
                       "numba:compile event of the run) and subtracted from every timed section; "
                       "startup_seconds is process start to the first frame (null for a later run of the "
                       "same process, which paid no start-up)",
        "_detector": detector,
        "_pose_sources": pose_sources,
        "config": {"detector": settings.detector, "tracker": settings.tracker, "eval": settings.eval.__dict__,
                   "dataset_root": str(settings.dataset_root), "lidar": settings.lidar, "seed": settings.seed},
    })
    _write_tables_and_figure(out, metrics, curves, pred_curves, f"{det_spec.name}: {detector.provenance}")
    return metrics


def _write_tables_and_figure(out: Path, metrics: dict[str, Any], curves: Any, pred_curves: Any, title: str) -> None:
    """The end of a run's outputs: the sweep tables, ``per_scene.md`` and ``four_panel.png``."""
    from framework.evaluation.scene_results import per_scene_markdown
    from framework.reports.names import run_name
    from framework.reports.plots import four_panel  # matplotlib: imported when the figure is drawn, not at start-up

    atomic_write_text(out / "curves.csv", curves.to_csv(index=False))
    atomic_write_text(out / "prediction_curves.csv", pred_curves.to_csv(index=False))
    atomic_write_text(out / "per_scene.md", f"# Per-scene results: {metrics['tracker']} on {metrics['detector']}\n\n"
                                            + per_scene_markdown(metrics))
    four_panel({run_name(metrics): (curves, pred_curves)}, out / "four_panel.png", title=title)
