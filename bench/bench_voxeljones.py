"""VoxelJones milliseconds per frame on one core: full and subselected, on real and simulated frames.

    NUMBA_NUM_THREADS=1 python bench/bench_voxeljones.py [--repeats 3] [--frames N] [--sets real,tracking] [--json OUT]

Sets (JSON keys ``real``, ``tracking``, ``simulated``):

* ``real``: every embedded KITTI object sweep (eight; 000134 is cut to the camera's field of view,
  19 k points instead of ~115 k, so it is cheap);
* ``tracking``: the real tracking sweeps of scene 0 (154 frames, the front half of each sweep,
  |azimuth| ≤ 90°, ~62 k points), the row "real tracking sweeps, scene 0";
* ``simulated``: frames of tracking scene 7 (cached simulator sweeps).

"Subselected" processes a third of the check tiles chosen by random priorities plus the free empty
tiles, as the track-before-detect mode does; the time includes the tile choice. Each figure is the
median over repeats of the mean per frame, with min and max, and the 1-minute load average before
and after (the machine may be shared: a load above the core count inflates the figure). "cpu min"
is the steadier figure on a shared machine: each frame's CPU-time minimum over the repeats, summed
over frames, per frame; "ratio" is full over subselected by it.

``--json OUT`` also writes every repeat's mean (``bench/run.py`` runs this file in a subprocess with
``NUMBA_NUM_THREADS=1`` and reads that file, so the calling process keeps its own thread count);
``--frames N`` keeps the first N frames of each set (a smoke test).
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from framework.io import atomic_write_json
from framework.kitti.calib import read_calibration
from framework.kitti.layout import default_root
from framework.kitti.lidar import read_velodyne, velodyne_path
from framework.lidar.cache import LidarCache
from framework.lidar.simulator import SimulatorParams
from framework.types import FrameInputs
from plugins.detectors.voxeljones.check import object_frame_indices
from plugins.detectors.voxeljones.detector import VoxelJones, VoxelJonesParams
from plugins.detectors.voxeljones.table import real_object_frames

#: Display names of the sets (JSON keys stay short).
SET_NAMES = {"real": "real object frames", "tracking": "real tracking sweeps, scene 0",
             "simulated": "simulated, scene 7"}


def frame_means(detector: VoxelJones, frames: list, subselect: bool, repeats: int,
                cpu_minima: list[float] | None = None) -> list[float]:
    """Mean ms per frame of each of ``repeats`` passes over ``frames`` (tile choice included when subselecting).

    ``cpu_minima``, when given, receives each frame's CPU-time minimum over the passes [ms]: on a
    shared machine their sum is the steadier figure (a mean of wall time mostly measures the
    neighbours).
    """
    rng = np.random.default_rng(0)
    means = []
    best = np.full(len(frames), np.inf)
    for _ in range(repeats):
        total = 0.0
        for q, (inputs, calibration) in enumerate(frames):
            detector.set_calibration(calibration)
            start, cpu = time.perf_counter(), time.process_time()
            if subselect:
                mask = detector.select_tiles(inputs, rng.random((20, 32)))
                inputs = FrameInputs(inputs.frame, inputs.ego_from_previous, inputs.future_ego, inputs.lidar,
                                     inputs.lidar_is_stand_in, mask)
            detector.detect(inputs)
            total += time.perf_counter() - start
            best[q] = min(best[q], time.process_time() - cpu)
        means.append(1000 * total / len(frames))
    if cpu_minima is not None:
        cpu_minima[:] = (1000 * best).tolist()
    return means


def time_frames(detector: VoxelJones, frames: list, subselect: bool, repeats: int) -> tuple[float, float, float]:
    """(median, min, max) over repeats of the mean ms per frame."""
    means = frame_means(detector, frames, subselect, repeats)
    return statistics.median(means), min(means), max(means)


def tracking_sweeps(root: Path, sequence: int = 0, max_frames: int | None = None) -> list:
    """The real tracking sweeps of ``sequence`` under ``root`` as ``(FrameInputs, calibration)`` pairs."""
    calibration = read_calibration(root / "training" / "calib" / f"{sequence:04d}.txt")
    out = []
    frame = 0
    while (max_frames is None or len(out) < max_frames) and velodyne_path(root, sequence, frame).is_file():
        lidar = read_velodyne(velodyne_path(root, sequence, frame))
        out.append((FrameInputs(frame, np.eye(4), np.zeros((0, 4, 4)), lidar), calibration))
        frame += 1
    return out


def load_frames(cache_dir: Path, max_frames: int | None = None,
                names: tuple[str, ...] = tuple(SET_NAMES)) -> dict[str, list]:
    """The object, real tracking and simulated frame sets as ``(FrameInputs, calibration)`` pairs.

    Simulated sweeps come from ``cache_dir`` when it exists (the runs' shared cache), else they are
    simulated into a temporary cache (slower, same sweeps). The tracking set is left out when the
    tree holds no real sweeps of scene 0; only the sets ``names`` are loaded.
    """
    root = default_root()
    object_root = root.parent / "kitti_object"
    real = [(inputs, calibration) for _, inputs, calibration in
            real_object_frames(object_root, object_frame_indices(object_root))]
    tracking = tracking_sweeps(root, 0, max_frames)
    calibration = read_calibration(root / "training" / "calib" / "0007.txt")
    simulated_frames = list(range(0, 300, 30))[:max_frames] if "simulated" in names else []
    with tempfile.TemporaryDirectory() as tmp:
        cache = LidarCache(cache_dir if cache_dir.is_dir() else tmp, SimulatorParams())
        simulated = [(FrameInputs(f, np.eye(4), np.zeros((0, 4, 4)), cache.sweep(root, 7, f), True), calibration)
                     for f in simulated_frames]
    sets = {"real": real[:max_frames], "tracking": tracking, "simulated": simulated}
    return {name: frames for name, frames in sets.items() if frames and name in names}


def measure(cache_dir: Path, repeats: int, max_frames: int | None = None,
            names: tuple[str, ...] = tuple(SET_NAMES)) -> dict[str, dict]:
    """Every figure: ``{"real/full": {"ms_per_frame": [per-repeat means], "frames": n, "load_average": ...}}``.

    ``load_average`` is the (1, 5, 15)-minute load average before and after the figure's repeats.
    """
    out = {}
    for name, frames in load_frames(cache_dir, max_frames, names).items():
        for subselect in (False, True):
            detector = VoxelJones(VoxelJonesParams(subselect=1 / 3 if subselect else 0.0))
            detector.set_calibration(frames[0][1])
            detector.detect(frames[0][0])  # load the numba kernels outside the timing
            before = os.getloadavg()
            minima: list[float] = []
            means = frame_means(detector, frames, subselect, repeats, minima)
            out[f"{name}/{'subselect' if subselect else 'full'}"] = {
                "ms_per_frame": means, "frames": len(frames), "set": SET_NAMES[name],
                "cpu_min_ms_per_frame": sum(minima) / len(minima),
                "point_frame": detector.point_frame,
                "load_average": {"before": list(before), "after": list(os.getloadavg())}}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--cache", type=Path, default=Path("results/cache/lidar"))
    parser.add_argument("--frames", type=int, default=None, help="first N frames of each set only (smoke test)")
    parser.add_argument("--json", type=Path, default=None, help="also write every repeat's figure here")
    parser.add_argument("--sets", default=",".join(SET_NAMES), help="comma-separated sets to time (default: all)")
    args = parser.parse_args()
    figures = measure(args.cache, args.repeats, args.frames, tuple(args.sets.split(",")))
    print(f"NUMBA_NUM_THREADS={os.environ.get('NUMBA_NUM_THREADS', 'unset')}, {os.cpu_count()} cores")
    print(f"{'frames':32s} {'n':>4s} {'mode':10s} {'median ms':>10s} {'min':>7s} {'max':>7s} {'cpu min':>8s} "
          f"{'ratio':>6s}  load avg before/after")
    for key, figure in figures.items():
        name, mode = key.split("/")
        means = figure["ms_per_frame"]
        load = figure["load_average"]
        cpu = figure["cpu_min_ms_per_frame"]
        full = figures.get(f"{name}/full", figure)["cpu_min_ms_per_frame"]
        ratio = f"{full / cpu:6.2f}" if mode == "subselect" else f"{'':6s}"
        print(f"{SET_NAMES[name]:32s} {figure['frames']:4d} {mode:10s} {statistics.median(means):10.1f} "
              f"{min(means):7.1f} {max(means):7.1f} {cpu:8.2f} {ratio}  {load['before'][0]:.2f} / "
              f"{load['after'][0]:.2f}")
    if args.json is not None:
        atomic_write_json(args.json, figures)


if __name__ == "__main__":
    main()
