"""Per-frame CPU time of ``ab3dmot`` (both presets) and ``none``: the per-frame minimum over passes, summed.

Why this measure: the machine is shared, so a pass's total is noisy; the minimum of each frame over
several passes keeps only the undisturbed runs and is comparable between two checkouts measured
back to back on the same frames. Only ``Tracker.step`` is timed (detections are read beforehand,
:func:`bench_trackers.prepare`). ``--profile`` adds a cProfile of one pass, to see where the time goes.

    python bench/bench_ab3dmot_profile.py [--passes 9] [--trackers ab3dmot ab3dmot:preset=2022 none] [--profile]

Run it from the checkout to be measured (the installed ``framework`` and ``plugins`` are imported).
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import tracker_frames
from bench_trackers import parse_tracker, prepare

from framework.plugins import build_registry

HORIZON = 10


def frame_times(name: str, values: dict, scenes: list, passes: int) -> np.ndarray:
    """``(passes, frames)`` CPU nanoseconds of every ``step`` (:func:`tracker_frames.frame_times` on CPU time)."""
    return tracker_frames.frame_times(name, values, scenes, passes, clock=time.process_time_ns)


def profile(name: str, values: dict, scenes: list) -> None:
    """cProfile of one pass, top functions by internal time."""
    tracker = build_registry().get("tracker", name).build(values)
    profiler = cProfile.Profile()
    for info, frames in scenes:
        tracker.start_sequence(info)
        for inputs, batches in frames:
            profiler.enable()
            tracker.step(inputs, batches)
            profiler.disable()
    pstats.Stats(profiler).sort_stats("tottime").print_stats(20)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--passes", type=int, default=9)
    parser.add_argument("--trackers", nargs="+", default=["ab3dmot", "ab3dmot:preset=2022", "none"])
    parser.add_argument("--profile", action="store_true")
    args = parser.parse_args()
    # The runner's horizon (eval.prediction_frames = 10), so the 1-second prediction is timed too.
    scenes = [(info, [(replace(inputs, horizon=HORIZON), batches) for inputs, batches in frames])
              for info, frames in prepare()]
    n_frames = sum(len(frames) for _, frames in scenes)
    print(f"{n_frames} frames, {args.passes} passes, per-frame CPU minimum summed; load {os.getloadavg()}")
    for item in args.trackers:
        name, values = parse_tracker(item)
        values = {k: str(v) if k == "preset" else v for k, v in values.items()}  # a preset is a name
        times = frame_times(name, values, scenes, args.passes)
        per_frame = times.min(axis=0).sum() / n_frames / 1e3
        print(f"{item:24s} {per_frame:8.1f} µs/frame  ({1e6 / per_frame:8.0f} frames/s)  load {os.getloadavg()[0]:.2f}")
        if args.profile:
            profile(name, values, scenes)


if __name__ == "__main__":
    main()
