"""Simulated lidar: sweeps per second on one core and cache size per sweep (issue 4 "Done when").

Run: ``NUMBA_NUM_THREADS=1 python bench/bench_lidar.py [sequence] [frames]``.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from framework.kitti.layout import default_root
from framework.lidar.simulator import LidarCache, SimulatorParams, simulate_tracking_frame


def main(sequence: int = 0, frames: int = 50) -> None:
    root = default_root()
    params = SimulatorParams()
    simulate_tracking_frame(root, sequence, 0, params)  # compile + build the drive's static world
    start = time.perf_counter()
    for frame in range(frames):
        simulate_tracking_frame(root, sequence, frame, params)
    elapsed = time.perf_counter() - start
    with tempfile.TemporaryDirectory() as tmp:
        cache = LidarCache(tmp, params)
        for frame in range(10):
            cache.sweep(root, sequence, frame)
        sizes = [p.stat().st_size for p in Path(tmp).rglob("*.bin")]
    print(f"sequence {sequence:04d}: {frames / elapsed:.1f} simulated sweeps/s on one core "
          f"({1000 * elapsed / frames:.1f} ms per sweep, ±{params.sensor.azimuth_half_fov_deg:.0f}° window)")
    print(f"cache: {sum(sizes) / len(sizes) / 1e6:.2f} MB per sweep (mean of {len(sizes)})")


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:3]))
