"""One scene, frame by frame: the frame inputs, detect (or read the cached detections), check, track, check.

The runner (:mod:`framework.runner`) owns the run; this module owns the frame loop it runs per scene, also
used on its own by the persistence analysis, the tests and the benchmarks.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from framework.api import Detector, PrioritisingTracker, TileSelectingDetector, Tracker
from framework.errors import RecordError
from framework.plugin_checks import checked_batches, checked_estimates, plugin_fault
from framework.progress import RunProgress, scene_progress
from framework.timing import CompileClock, CompileNotice, StartupClock, Stopwatch
from framework.types import Detections, FrameInputs, SequenceInfo, TrackEstimates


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
                       lidar_is_stand_in=bool(lidar is not None and lidar.is_stand_in_for(info.sequence)),
                       horizon=horizon)


def run_scene(detector: Detector, tracker: Tracker, info: SequenceInfo, first: int, end: int,
              horizon: int, progress: bool | RunProgress = False, lidar: Any = None,
              tracker_watch: Stopwatch | None = None,
              detector_watch: Stopwatch | None = None, detector_name: str | None = None,
              tracker_name: str | None = None, cached: Sequence[tuple[Detections, ...]] | None = None,
              collect: list[tuple[Detections, ...]] | None = None,
              cut: Callable[[Sequence[Detections]], tuple[Detections, ...]] | None = None,
              ) -> tuple[list[TrackEstimates], int]:
    """Run one scene frame by frame.

    Returns the estimates and the number of frames timed. ``tracker_watch`` accumulates the time
    of ``Tracker.step`` and ``detector_watch`` that of detecting (tile selection +
    ``Detector.detect``), both without numba compilation; the first frame of a scene is not
    timed, because kernels are loaded from numba's cache there.

    What each plugin returns is checked (:func:`checked_batches`, :func:`checked_estimates`) and a
    fault raises :class:`PluginError` naming ``detector_name`` / ``tracker_name`` (the registered
    names; the class names when not given).

    ``cached``: the scene's batches, frame by frame, from :mod:`framework.detection_cache` — the detector
    is then not called at all; ``collect``: a list that receives each frame's checked batches (to store);
    ``cut``: applied to the detector's batches before the tracker sees them (``collect`` gets them uncut:
    :mod:`framework.probability_cuts`).
    """
    det_name = detector_name or type(detector).__name__
    trk_name = tracker_name or type(tracker).__name__
    clock = tracker_watch.clock if tracker_watch else detector_watch.clock if detector_watch else CompileClock()
    tracker_watch = tracker_watch or Stopwatch(clock)
    detector_watch = detector_watch or Stopwatch(clock)
    if cached is None:
        detector.start_sequence(info)
        source: Any = _LiveDetections(detector, tracker, detector_watch, det_name, first, collect, cut)
    else:
        source = _CachedDetections(cached, first)
    tracker.start_sequence(info)
    motions = scene_motions(info, first)
    StartupClock.mark_first_frame()
    with scene_progress(progress, info.sequence, first, end) as run_progress:
        frames, bar = run_progress.frames(first, end)
        with clock.observed(CompileNotice(bar)):
            estimates = _frame_loop(frames, source, tracker, info, first, horizon, motions, lidar, tracker_watch,
                                    trk_name)
    return estimates, max(end - first - 1, 0)


@dataclass
class _LiveDetections:
    """Each frame's batches from the detector: tile selection, ``detect``, the boundary check."""

    detector: Detector
    tracker: Tracker
    watch: Stopwatch
    name: str
    first: int
    collect: list[tuple[Detections, ...]] | None
    cut: Callable[[Sequence[Detections]], tuple[Detections, ...]] | None = None

    def __post_init__(self) -> None:
        # Once per scene: isinstance against runtime-checkable protocols costs microseconds a frame.
        self.selects_tiles = isinstance(self.detector, TileSelectingDetector) and isinstance(
            self.tracker, PrioritisingTracker)

    def __call__(self, inputs: FrameInputs) -> tuple[FrameInputs, tuple[Detections, ...]]:
        frame = inputs.frame
        try:
            with self.watch.timing(counted=frame != self.first):
                if self.selects_tiles:
                    mask = self.detector.select_tiles(inputs, self.tracker.detection_priorities())
                    if mask is not None:
                        inputs = dataclasses.replace(inputs, tile_mask=mask)
                result = self.detector.detect(inputs)
        except RecordError as error:  # an InputError names a file: the file's fault, passed through
            raise plugin_fault(error, "detector", self.name, frame) from error
        batches = checked_batches(result, frame, self.name)
        if self.collect is not None:
            self.collect.append(batches)
        return inputs, batches if self.cut is None else self.cut(batches)


@dataclass
class _CachedDetections:
    """Each frame's batches from a detection-cache entry (checked when the entry was read)."""

    scene: Sequence[tuple[Detections, ...]]
    first: int

    def __call__(self, inputs: FrameInputs) -> tuple[FrameInputs, tuple[Detections, ...]]:
        return inputs, self.scene[inputs.frame - self.first]


def _frame_loop(frames: Iterable[int], source: Any, tracker: Tracker, info: SequenceInfo, first: int, horizon: int,
                motions: Any, lidar: Any, tracker_watch: Stopwatch, trk_name: str) -> list[TrackEstimates]:
    """The frames of one scene: detect (or read), check, track, check (see :func:`run_scene`)."""
    estimates = []
    for frame in frames:
        inputs, batches = source(frame_inputs(info, frame, first, horizon, motions, lidar))
        try:
            with tracker_watch.timing(counted=frame != first):
                est = tracker.step(inputs, batches)
        except RecordError as error:  # an InputError names a file: the file's fault, passed through
            raise plugin_fault(error, "tracker", trk_name, frame) from error
        estimates.append(checked_estimates(est, frame, horizon, trk_name))
    return estimates
