"""Tracker frames per second on the paper scenes (median of repeats, min and max).

Only ``Tracker.step`` is timed (the runner's convention): detections are read and calibrated
once beforehand, so the figure excludes detection, file I/O and evaluation.

    python bench/bench_trackers.py [--repeats 3] [--trackers none ab3dmot ab3dmot:preset=2022 pdfmht ...]

``prepare``, ``parse_tracker``, ``tracker_rates`` and ``time_tracker`` are also used by
``bench/run.py`` (the combined benchmark), so this file stays importable without side effects.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time
from collections.abc import Callable

import numpy as np

from framework.kitti.calib import read_calibration
from framework.kitti.layout import KittiTrackingRoot, default_root, resolve_scenes
from framework.kitti.poses import load_ego_poses
from framework.plugins import build_registry
from framework.types import FrameInputs, SequenceInfo

#: Timed by default: the no-tracking baseline, AB3DMOT in both presets, PDFMHT single and 10 hypotheses.
DEFAULT_TRACKERS = ["none", "ab3dmot", "ab3dmot:preset=2022", "pdfmht", "pdfmht:hypotheses=10"]


def prepare(detector_name: str = "pointrcnn",
            max_frames: int | None = None) -> list[tuple[SequenceInfo, list[tuple[FrameInputs, tuple]]]]:
    """Every paper scene's frame inputs and detections, computed once so that only tracking is timed.

    ``max_frames`` keeps the first frames of each scene only (a quick smoke test, not a figure to quote).
    """
    registry = build_registry()
    root = KittiTrackingRoot(default_root())
    detector = registry.get("detector", detector_name).build({"path": str(default_root() / "detections" /
                                                                        detector_name)})
    scenes = []
    for seq, first, end in resolve_scenes("paper", root):
        poses = load_ego_poses(root.root, seq)
        info = SequenceInfo(seq, np.arange(first, end), read_calibration(root.calib_path(seq)), poses)
        detector.start_sequence(info)
        frames = []
        for k in range(first, end if max_frames is None else min(end, first + max_frames)):
            ego = np.eye(4) if k == first else info.bev_motion(k - 1, k)
            future = np.stack([info.bev_motion(j - 1, j) for j in range(k + 1, min(k + 11, len(poses)))]) \
                if k + 1 < len(poses) else np.zeros((0, 4, 4))
            inputs = FrameInputs(k, ego, future)
            frames.append((inputs, (detector.detect(inputs),)))
        scenes.append((info, frames))
    return scenes


def parse_tracker(item: str) -> tuple[str, dict]:
    """``"pdfmht:hypotheses=10,genuity=false"`` → ``("pdfmht", {"hypotheses": 10, "genuity": False})``.

    A value takes the type of the tracker's params field of that name (``preset=2022`` stays the string
    ``"2022"`` for AB3DMOT, whose presets are strings), as the Hydra schema would make it.
    """
    name, _, options = item.partition(":")
    spec = build_registry().get("tracker", name)
    types = {f.name: str(f.type) for f in dataclasses.fields(spec.params)}
    values: dict = {}
    for option in filter(None, options.split(",")):
        key, _, value = option.partition("=")
        declared = types.get(key, "")
        if declared == "bool":
            values[key] = value.lower() in ("true", "1", "yes")
        elif declared == "int":
            values[key] = int(value)
        elif declared == "float":
            values[key] = float(value)
        else:
            values[key] = value
    return name, values


def frame_times(name: str, values: dict, scenes: list, passes: int,
                clock: Callable[[], int] = time.perf_counter_ns) -> np.ndarray:
    """``(passes, frames)`` nanoseconds of ``Tracker.step``, a fresh tracker per pass.

    The first frames of the first scene are stepped once before each pass, outside the timing, so
    numba compilation (or loading its cache) is not counted (as :func:`tracker_rates` relies on).
    """
    spec = build_registry().get("tracker", name)
    n_frames = sum(len(frames) for _, frames in scenes)
    times = np.zeros((passes, n_frames), np.int64)
    for p in range(passes):
        tracker = spec.build(values)
        warm_info, warm_frames = scenes[0]
        tracker.start_sequence(warm_info)
        for inputs, batches in warm_frames[:3]:
            tracker.step(inputs, batches)
        column = 0
        for info, frames in scenes:
            tracker.start_sequence(info)
            for inputs, batches in frames:
                start = clock()
                tracker.step(inputs, batches)
                times[p, column] = clock() - start
                column += 1
    return times


def tracker_rates(name: str, values: dict, scenes: list, repeats: int) -> list[float]:
    """Frames/s of one tracker in each of ``repeats`` passes over all scenes (:func:`frame_times`)."""
    times = frame_times(name, values, scenes, repeats)
    return [times.shape[1] / (row.sum() / 1e9) for row in times]


def time_tracker(name: str, values: dict, scenes: list, repeats: int) -> tuple[float, float, float]:
    """Frames/s of one tracker: (median, min, max) over ``repeats`` passes over all scenes."""
    rates = tracker_rates(name, values, scenes, repeats)
    return statistics.median(rates), min(rates), max(rates)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--trackers", nargs="+", default=DEFAULT_TRACKERS,
                        help="tracker names, optionally name:key=value,key=value")
    args = parser.parse_args()
    scenes = prepare()
    n_frames = sum(len(frames) for _, frames in scenes)
    print(f"paper scenes: {len(scenes)} scenes, {n_frames} frames; timing Tracker.step only, {args.repeats} repeats")
    print(f"{'tracker':24s} {'median fps':>11s} {'min':>8s} {'max':>8s}")
    for item in args.trackers:
        name, values = parse_tracker(item)
        med, lo, hi = time_tracker(name, values, scenes, args.repeats)
        print(f"{item:24s} {med:11.0f} {lo:8.0f} {hi:8.0f}")


if __name__ == "__main__":
    main()
