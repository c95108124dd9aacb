"""VoxelJones milliseconds per frame on one core: full and subselected, real and simulated frames.

    NUMBA_NUM_THREADS=1 python bench/bench_voxeljones.py [--repeats 3]

Real frames: the six embedded KITTI object sweeps. Simulated: frames of tracking scene 7 (cached
simulator sweeps). "Subselected" processes a third of the check tiles chosen by random priorities
plus the free empty tiles, as the track-before-detect mode does; the time includes the tile choice.
Each figure is the median over repeats of the mean per frame, with min and max.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from framework.kitti.calib import read_calibration
from framework.kitti.layout import default_root
from framework.lidar.simulator import LidarCache, SimulatorParams
from framework.types import FrameInputs
from plugins.detectors.voxeljones.detector import VoxelJones, VoxelJonesParams
from plugins.detectors.voxeljones.table import real_object_frames


def time_frames(detector: VoxelJones, frames: list, subselect: bool, repeats: int) -> tuple[float, float, float]:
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
    return statistics.median(means), min(means), max(means)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--cache", type=Path, default=Path("results/cache/lidar"))
    args = parser.parse_args()
    root = default_root()
    real = [(inputs, calibration) for _, inputs, calibration in real_object_frames(root.parent / "kitti_object")]
    calibration = read_calibration(root / "training" / "calib" / "0007.txt")
    with tempfile.TemporaryDirectory() as tmp:
        cache = LidarCache(args.cache if args.cache.is_dir() else tmp, SimulatorParams())
        simulated = [(FrameInputs(f, np.eye(4), np.zeros((0, 4, 4)), cache.sweep(root, 7, f), True), calibration)
                     for f in range(0, 300, 30)]
    print(f"{'frames':10s} {'mode':12s} {'median ms':>10s} {'min':>7s} {'max':>7s}")
    for name, frames in (("real", real), ("simulated", simulated)):
        for subselect in (False, True):
            detector = VoxelJones(VoxelJonesParams(subselect=1 / 3 if subselect else 0.0))
            detector.set_calibration(frames[0][1])
            detector.detect(frames[0][0])  # load the numba kernels outside the timing
            med, lo, hi = time_frames(detector, frames, subselect, args.repeats)
            print(f"{name:10s} {'subselect' if subselect else 'full':12s} {med:10.1f} {lo:7.1f} {hi:7.1f}")


if __name__ == "__main__":
    main()
