"""PDFMHT per-frame CPU time (issue 17): the per-frame minimum over passes, summed, and where it goes.

Why the minimum: the machine is shared, so a frame's time is its true cost plus noise that only adds.
Each of ``--passes`` passes runs a fresh tracker over the same frames; a frame's figure is its
smallest CPU time (``time.process_time_ns``) over the passes, and the run's figure is the sum over
frames. Frames are prepared once, as the runner makes them (``framework.runner.frame_inputs``, with
the 10-frame prediction horizon, so the report's predict-ahead is timed), so only ``Tracker.step``
is timed.

    python bench/bench_pdfmht_profile.py [--options hypotheses=10] [--scenes paper|0] [--lidar real]
                                         [--passes 9] [--profile] [--json out.json]

The file imports only the framework's public modules, so the same command run with another
checkout's interpreter (``/work/main/.venv/bin/python bench/bench_pdfmht_profile.py``) times that
checkout's tracker on the same frames: compare two checkouts back to back in separate processes.
``--profile`` adds a cProfile of one more pass (own time per function), to see where the time goes.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import time

import numpy as np

import framework
from framework.kitti.layout import KittiTrackingRoot, default_root, resolve_scenes
from framework.plugins import build_registry
from framework.runner import checked_batches, frame_inputs, load_scene, scene_motions

HORIZON = 10  #: eval.prediction_frames of the paper runs


def prepare(detector_name: str, scenes_spec: object, lidar: str | None) -> list:
    """``[(info, [(inputs, batches), …]), …]`` for every scene: detections and (optionally) real sweeps read once."""
    registry = build_registry()
    root = KittiTrackingRoot(default_root())
    detector = registry.get("detector", detector_name).build({"path": str(default_root() / "detections" /
                                                                        detector_name)})
    source = None
    if lidar == "real":
        from framework.lidar.sources import RealLidar

        source = RealLidar(default_root())
    scenes = []
    for seq, first, end in resolve_scenes(scenes_spec, root):
        info = load_scene(root, seq, first, end, 0).info
        motions = scene_motions(info, first)
        detector.start_sequence(info)
        frames = []
        for k in range(first, end):
            inputs = frame_inputs(info, k, first, HORIZON, motions, source)
            frames.append((inputs, checked_batches(detector.detect(inputs), k, detector_name)))
        scenes.append((info, frames))
    return scenes


def one_pass(tracker, scenes: list) -> tuple[np.ndarray, list]:
    """CPU ns of every frame's ``step`` and the estimates, with a fresh sequence start per scene."""
    times, outputs = [], []
    for info, frames in scenes:
        tracker.start_sequence(info)
        for inputs, batches in frames:
            start = time.process_time_ns()
            out = tracker.step(inputs, batches)
            times.append(time.process_time_ns() - start)
            outputs.append(out)
    return np.array(times, np.int64), outputs


def signature(outputs: list) -> str:
    """A digest of every estimate (ids, boxes, scores, predictions), to see that passes agree bit for bit."""
    import hashlib

    h = hashlib.sha256()
    for e in outputs:
        h.update(np.ascontiguousarray(e.track_id).tobytes())
        h.update(np.ascontiguousarray(e.boxes.bev).tobytes())
        h.update(np.ascontiguousarray(e.score).tobytes())
        for horizon, boxes in sorted(e.predicted.items()):
            h.update(str(horizon).encode())
            h.update(np.ascontiguousarray(boxes.bev).tobytes())
    return h.hexdigest()[:16]


def parse_options(items: list[str]) -> dict:
    """``["hypotheses=10", "visibility=lidar"]`` → ``{"hypotheses": 10, "visibility": "lidar"}``."""
    values: dict = {}
    for item in items:
        key, _, value = item.partition("=")
        values[key] = int(value) if value.isdigit() else value
    return values


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--detector", default="pointrcnn")
    parser.add_argument("--options", nargs="*", default=[], help="tracker.key=value items, without 'tracker.'")
    parser.add_argument("--scenes", default="paper", help="paper, train, or comma-separated sequence numbers")
    parser.add_argument("--lidar", choices=["real"], default=None, help="read real sweeps (visibility=lidar)")
    parser.add_argument("--passes", type=int, default=9)
    parser.add_argument("--profile", action="store_true", help="cProfile one extra pass (own time per function)")
    parser.add_argument("--json", default=None, help="append the result as one JSON line to this file")
    args = parser.parse_args()
    scenes_spec = args.scenes if args.scenes in ("paper", "train") else [int(s) for s in args.scenes.split(",")]
    scenes = prepare(args.detector, scenes_spec, args.lidar)
    spec = build_registry().get("tracker", "pdfmht")
    values = parse_options(args.options)
    passes, digests = [], set()
    for _ in range(args.passes):
        tracker = spec.build(values)
        tracker.start_sequence(scenes[0][0])
        for inputs, batches in scenes[0][1][:3]:  # numba compilation or cache loading, untimed
            tracker.step(inputs, batches)
        times, outputs = one_pass(tracker, scenes)
        passes.append(times)
        digests.add(signature(outputs))
    per_frame = np.min(np.stack(passes), axis=0)
    n = len(per_frame)
    result = {"code": os.path.dirname(os.path.dirname(framework.__file__)), "options": values,
              "scenes": args.scenes, "frames": n, "passes": args.passes,
              "sum_of_min_ms": per_frame.sum() / 1e6, "us_per_frame": per_frame.sum() / 1e3 / n,
              "median_frame_us": float(np.median(per_frame)) / 1e3, "digest": sorted(digests),
              "loadavg": os.getloadavg()}
    print(json.dumps(result))
    if args.json:
        with open(args.json, "a") as f:
            f.write(json.dumps(result) + "\n")
    if args.profile:
        tracker = spec.build(values)
        profiler = cProfile.Profile(time.process_time)
        profiler.enable()
        one_pass(tracker, scenes)
        profiler.disable()
        pstats.Stats(profiler).sort_stats("tottime").print_stats(35)


if __name__ == "__main__":
    main()
