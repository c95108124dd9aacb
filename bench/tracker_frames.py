"""Tracker step time per frame, the clean way: per frame the minimum over passes, summed over frames.

    NUMBA_NUM_THREADS=1 python bench/tracker_frames.py [--passes 9] [--max-frames N] [--json OUT] [TRACKER ...]

Why the per-frame minimum: on a shared machine a pass's total absorbs every interruption of every frame,
so two passes of the same code differ by more than most optimisations gain. A frame's fastest pass is
the one nobody interrupted; summing those minimums gives a figure that is stable to a few per cent
under load, which is what "before → after" comparisons need. Each pass builds a fresh tracker and steps
every paper scene in order (a tracker's state depends on the frames before), so frame ``k`` of every pass
does the same work. ``bench/run.py`` runs this file in a subprocess with ``NUMBA_NUM_THREADS=1`` (one
core: the figure must not depend on what else shares the machine's cores) and reads ``--json``.

Per tracker the JSON has ``pass_frames_per_s`` (every pass's frames/s: their median and min are the
ordinary figures), ``clean_us_per_frame`` (the summed per-frame minimum over the frame count) and
``clean_frames_per_s`` (its inverse), plus the load average before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.append(str(Path(__file__).resolve().parent))
import bench_trackers
from bench_trackers import frame_times


def clean_figures(times: np.ndarray) -> dict[str, Any]:
    """The figures of a ``(passes, frames)`` nanosecond table: every pass's frames/s and the clean per-frame minimum."""
    n_frames = times.shape[1]
    clean_ns = int(times.min(axis=0).sum())
    return {"frames": n_frames, "passes": times.shape[0],
            "pass_frames_per_s": [n_frames / (total * 1e-9) for total in times.sum(axis=1).tolist()],
            "clean_us_per_frame": clean_ns / n_frames / 1e3,
            "clean_frames_per_s": n_frames / (clean_ns * 1e-9)}


def load_average() -> list[float] | None:
    return list(os.getloadavg()) if hasattr(os, "getloadavg") else None


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("trackers", nargs="*", default=bench_trackers.DEFAULT_TRACKERS,
                        help="name or name:key=value,key=value (default: %(default)s)")
    parser.add_argument("--passes", type=int, default=9)
    parser.add_argument("--max-frames", type=int, default=None, help="first N frames of each scene (smoke test)")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    scenes = bench_trackers.prepare("pointrcnn", args.max_frames)
    out: dict[str, Any] = {"numba_threads": os.environ.get("NUMBA_NUM_THREADS")}
    for item in args.trackers:
        name, values = bench_trackers.parse_tracker(item)
        start_load = load_average()
        try:
            figures = clean_figures(frame_times(name, values, scenes, args.passes))
        except Exception as error:  # one tracker's bug must not cost the others' figures
            figures = {"error": f"{type(error).__name__}: {error}"}
        out[item] = {**figures, "load_average": {"start": start_load, "end": load_average()}}
        if "error" not in figures:
            print(f"{item:24s} clean {figures['clean_us_per_frame']:9.1f} µs/frame "
                  f"({figures['clean_frames_per_s']:7.0f} frames/s), load {out[item]['load_average']['end']}",
                  file=sys.stderr, flush=True)
    if args.json is not None:
        args.json.write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
