"""VoxelJones per frame on one core, per stage, and the detections themselves, for one checkout of the code.

    NUMBA_NUM_THREADS=1 python bench/bench_voxeljones_profile.py [--repo DIR] [--repeats 9] [--frames N]
        [--dump OUT.npz] [--stages] [--json OUT]

Why a second bench next to :mod:`bench_voxeljones`: speed work on the detector must show *where*
the time goes and that the output did not move. This one

* times every frame ``--repeats`` times and sums the per-frame **minimum** (robust on a shared
  machine, where a mean mostly measures the neighbours), in CPU time (``process_time_ns``) and
  wall time, for the full and the subselected mode (``detector.subselect = 1/3``, fixed random
  priorities per frame, tile choice included), on the eight real KITTI object frames and the 154
  real tracking sweeps of scene 0;
* splits the full mode by the detector's own ``timings`` (ground fit, cascade incl. point
  preparation, the rest), which every checkout has;
* with ``--stages``, splits the tile work of this checkout further, full and subselected
  (:mod:`bench_voxeljones_stages`);
* with ``--dump``, saves every frame's boxes, scores and probabilities in both modes, so two
  checkouts can be compared array-equal (``--compare A.npz B.npz``).

``--repo DIR`` runs another checkout's code (e.g. ``/work/main`` with its own venv's python), so the
same script measures both sides back to back on the same frames. The load average before and
after each figure is printed with it.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any


def _use_repo(repo: Path) -> None:
    sys.path.insert(0, str(repo.resolve()))
    os.chdir(repo)


def load_sets(max_frames: int | None) -> dict[str, list]:
    """``{"object": [...], "tracking": [...]}`` of ``(FrameInputs, calibration)`` pairs (real lidar only)."""
    import numpy as np

    from framework.kitti.calib import read_calibration
    from framework.kitti.layout import default_root
    from framework.kitti.lidar import read_velodyne, velodyne_path
    from framework.types import FrameInputs
    from plugins.detectors.voxeljones.check import object_frame_indices
    from plugins.detectors.voxeljones.table import real_object_frames

    root = default_root()
    object_root = root.parent / "kitti_object"
    objects = [(inputs, calibration) for _, inputs, calibration in
               real_object_frames(object_root, object_frame_indices(object_root))]
    calibration = read_calibration(root / "training" / "calib" / "0000.txt")
    tracking = []
    frame = 0
    while velodyne_path(root, 0, frame).is_file() and (max_frames is None or frame < max_frames):
        lidar = read_velodyne(velodyne_path(root, 0, frame))
        tracking.append((FrameInputs(frame, np.eye(4), np.zeros((0, 4, 4)), lidar), calibration))
        frame += 1
    return {"object": objects[:max_frames], "tracking": tracking}


def _masked(detector: Any, inputs: Any, priorities: Any) -> Any:  # Any: the types of whichever checkout runs
    from framework.types import FrameInputs

    mask = detector.select_tiles(inputs, priorities)
    return FrameInputs(inputs.frame, inputs.ego_from_previous, inputs.future_ego, inputs.lidar,
                       inputs.lidar_is_stand_in, mask)


def priorities_of(frame: int) -> Any:
    """Fixed random tile priorities of a frame (the same on every repeat and every checkout)."""
    import numpy as np

    return np.random.default_rng(1000 + frame).random((20, 32))


def time_set(frames: list, subselect: bool, repeats: int) -> dict:
    """Per-frame minimum over ``repeats`` of CPU and wall ns, and of each ``timings`` entry, summed over frames."""
    from plugins.detectors.voxeljones.detector import VoxelJones, VoxelJonesParams

    detector = VoxelJones(VoxelJonesParams(subselect=1 / 3 if subselect else 0.0))
    detector.set_calibration(frames[0][1])
    detector.detect(frames[0][0])  # load the numba kernels outside the timing
    best = [dict(cpu=float("inf"), wall=float("inf"), ground=float("inf"), cascade=float("inf"))
            for _ in frames]
    before = os.getloadavg()
    for _ in range(repeats):
        for q, (inputs, calibration) in enumerate(frames):
            detector.set_calibration(calibration)
            c0, w0 = time.process_time_ns(), time.perf_counter_ns()
            if subselect:
                inputs = _masked(detector, inputs, priorities_of(inputs.frame))
            detector.detect(inputs)
            cpu, wall = time.process_time_ns() - c0, time.perf_counter_ns() - w0
            b = best[q]
            b["cpu"], b["wall"] = min(b["cpu"], cpu), min(b["wall"], wall)
            b["ground"] = min(b["ground"], 1e9 * detector.timings.get("ground", 0.0))
            b["cascade"] = min(b["cascade"], 1e9 * detector.timings.get("cascade", 0.0))
    n = len(frames)
    return {key: sum(b[key] for b in best) / n / 1e6 for key in best[0]} | {
        "frames": n, "load_before": before[0], "load_after": os.getloadavg()[0]}


def dump(sets: dict[str, list], out: Path) -> None:
    """Every frame's boxes, scores and probabilities in both modes into ``out`` (npz)."""
    import numpy as np

    from plugins.detectors.voxeljones.detector import VoxelJones, VoxelJonesParams

    arrays = {}
    for subselect in (False, True):
        detector = VoxelJones(VoxelJonesParams(subselect=1 / 3 if subselect else 0.0))
        mode = "subselect" if subselect else "full"
        for name, frames in sets.items():
            for inputs, calibration in frames:
                detector.set_calibration(calibration)
                if subselect:
                    inputs = _masked(detector, inputs, priorities_of(inputs.frame))
                det = detector.detect(inputs)
                key = f"{mode}/{name}/{inputs.frame}"
                arrays[f"{key}/bev"] = det.boxes.bev
                arrays[f"{key}/z"] = det.boxes.z
                arrays[f"{key}/hh"] = det.boxes.half_height
                arrays[f"{key}/score"] = det.score
                arrays[f"{key}/probability"] = det.probability
                arrays[f"{key}/tile"] = det.extras["tile"]
                arrays[f"{key}/window"] = det.extras["window"]
    np.savez(out, **arrays)


def compare(a: Path, b: Path) -> bool:
    """True when the two dumps hold the same keys and array-equal values (prints the first differences)."""
    import numpy as np

    with np.load(a) as da, np.load(b) as db:
        keys_a, keys_b = set(da.files), set(db.files)
        same = keys_a == keys_b
        if not same:
            print(f"keys differ: {sorted(keys_a ^ keys_b)[:10]}")
        differ = [k for k in sorted(keys_a & keys_b) if not np.array_equal(da[k], db[k])]
        frames = {k.rsplit("/", 1)[0] for k in keys_a & keys_b}
        print(f"{len(frames)} frame×mode records, {len(keys_a & keys_b)} arrays, {len(differ)} differ"
              + (f": {differ[:10]}" if differ else ""))
        return same and not differ


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repo", type=Path, default=Path(__file__).resolve().parents[1])
    parser.add_argument("--repeats", type=int, default=9)
    parser.add_argument("--frames", type=int, default=None, help="first N frames of each set only")
    parser.add_argument("--dump", type=Path, default=None, help="save the detections here and do not time")
    parser.add_argument("--compare", type=Path, nargs=2, default=None, help="compare two dumps and exit")
    parser.add_argument("--stages", action="store_true", help="also split the tile work (this checkout only)")
    parser.add_argument("--sets", default="object,tracking")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    if args.compare is not None:
        sys.exit(0 if compare(*args.compare) else 1)
    here = Path(__file__).resolve().parent
    _use_repo(args.repo)
    sets = {k: v for k, v in load_sets(args.frames).items() if k in args.sets.split(",")}
    if args.dump is not None:
        dump(sets, args.dump.resolve() if args.dump.is_absolute() else Path.cwd() / args.dump)
        return
    print(f"repo {args.repo}, NUMBA_NUM_THREADS={os.environ.get('NUMBA_NUM_THREADS', 'unset')}, "
          f"min over {args.repeats} repeats per frame")
    print(f"{'set':9s} {'n':>4s} {'mode':10s} {'cpu ms':>7s} {'wall ms':>8s} {'ground':>7s} {'cascade':>8s}  load")
    figures = {}
    for name, frames in sets.items():
        for subselect in (False, True):
            f = time_set(frames, subselect, args.repeats)
            mode = "subselect" if subselect else "full"
            figures[f"{name}/{mode}"] = f
            print(f"{name:9s} {f['frames']:4d} {mode:10s} {f['cpu']:7.2f} {f['wall']:8.2f} {f['ground']:7.2f} "
                  f"{f['cascade']:8.2f}  {f['load_before']:.2f}/{f['load_after']:.2f}", flush=True)
    if args.stages:
        sys.path.insert(0, str(here))
        from bench_voxeljones_stages import stage_profile

        for name, frames in sets.items():
            for subselect in (False, True):
                figures[f"{name}/stages{'/subselect' if subselect else ''}"] = stage_profile(frames, args.repeats,
                                                                                           subselect)
    if args.json is not None:
        args.json.write_text(json.dumps(figures, indent=1))


if __name__ == "__main__":
    main()
