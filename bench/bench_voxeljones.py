"""VoxelJones milliseconds per frame on one core: full and subselected, real and simulated frames.

    NUMBA_NUM_THREADS=1 python bench/bench_voxeljones.py [--repeats 3] [--frames N] [--json OUT]

Real frames: the six embedded KITTI object sweeps. Simulated: frames of tracking scene 7 (cached
simulator sweeps). "Subselected" processes a third of the check tiles chosen by random priorities
plus the free empty tiles, as the track-before-detect mode does; the time includes the tile choice.
Each figure is the median over repeats of the mean per frame, with min and max.

``--json OUT`` also writes every repeat's mean (``bench/run.py`` runs this file in a subprocess with
``NUMBA_NUM_THREADS=1`` and reads that file, so the calling process keeps its own thread count);
``--frames N`` keeps the first N frames of each set (a smoke test).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from framework.io import atomic_write_json
from framework.kitti.calib import read_calibration
from framework.kitti.layout import default_root
from framework.lidar.cache import LidarCache
from framework.lidar.simulator import SimulatorParams
from framework.types import FrameInputs
from plugins.detectors.voxeljones.detector import VoxelJones, VoxelJonesParams
from plugins.detectors.voxeljones.table import real_object_frames


def frame_means(detector: VoxelJones, frames: list, subselect: bool, repeats: int) -> list[float]:
    """Mean ms per frame of each of ``repeats`` passes over ``frames`` (tile choice included when subselecting)."""
    rng = np.random.default_rng(0)
    means = []
    for _ in range(repeats):
        total = 0.0
        for inputs, calibration in frames:
            detector.set_calibration(calibration)
            start = time.perf_counter()
            if subselect:
                mask = detector.select_tiles(inputs, rng.random((20, 32)))
                inputs = FrameInputs(inputs.frame, inputs.ego_from_previous, inputs.future_ego, inputs.lidar,
                                     inputs.lidar_is_stand_in, mask)
            detector.detect(inputs)
            total += time.perf_counter() - start
        means.append(1000 * total / len(frames))
    return means


def time_frames(detector: VoxelJones, frames: list, subselect: bool, repeats: int) -> tuple[float, float, float]:
    """(median, min, max) over repeats of the mean ms per frame."""
    means = frame_means(detector, frames, subselect, repeats)
    return statistics.median(means), min(means), max(means)


def load_frames(cache_dir: Path, max_frames: int | None = None) -> dict[str, list]:
    """The real and the simulated frame sets as ``(FrameInputs, calibration)`` pairs.

    Simulated sweeps come from ``cache_dir`` when it exists (the runs' shared cache), else they are
    simulated into a temporary cache (slower, same sweeps).
    """
    root = default_root()
    real = [(inputs, calibration) for _, inputs, calibration in real_object_frames(root.parent / "kitti_object")]
    calibration = read_calibration(root / "training" / "calib" / "0007.txt")
    simulated_frames = list(range(0, 300, 30))[:max_frames]
    with tempfile.TemporaryDirectory() as tmp:
        cache = LidarCache(cache_dir if cache_dir.is_dir() else tmp, SimulatorParams())
        simulated = [(FrameInputs(f, np.eye(4), np.zeros((0, 4, 4)), cache.sweep(root, 7, f), True), calibration)
                     for f in simulated_frames]
    return {"real": real[:max_frames], "simulated": simulated}


def measure(cache_dir: Path, repeats: int, max_frames: int | None = None) -> dict[str, dict]:
    """Every figure: ``{"real/full": {"ms_per_frame": [per-repeat means], "frames": n}, ...}``."""
    out = {}
    for name, frames in load_frames(cache_dir, max_frames).items():
        for subselect in (False, True):
            detector = VoxelJones(VoxelJonesParams(subselect=1 / 3 if subselect else 0.0))
            detector.set_calibration(frames[0][1])
            detector.detect(frames[0][0])  # load the numba kernels outside the timing
            out[f"{name}/{'subselect' if subselect else 'full'}"] = {
                "ms_per_frame": frame_means(detector, frames, subselect, repeats), "frames": len(frames)}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--cache", type=Path, default=Path("results/cache/lidar"))
    parser.add_argument("--frames", type=int, default=None, help="first N frames of each set only (smoke test)")
    parser.add_argument("--json", type=Path, default=None, help="also write every repeat's figure here")
    args = parser.parse_args()
    figures = measure(args.cache, args.repeats, args.frames)
    print(f"{'frames':10s} {'mode':12s} {'median ms':>10s} {'min':>7s} {'max':>7s}")
    for key, figure in figures.items():
        name, mode = key.split("/")
        means = figure["ms_per_frame"]
        print(f"{name:10s} {mode:12s} {statistics.median(means):10.1f} {min(means):7.1f} {max(means):7.1f}")
    if args.json is not None:
        atomic_write_json(args.json, figures)


if __name__ == "__main__":
    main()
