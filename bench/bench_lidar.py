"""Simulated lidar: sweeps per second on one core and cache size per sweep (issue 4 "Done when").

Run: ``NUMBA_NUM_THREADS=1 python bench/bench_lidar.py [sequence] [frames]``.

``sweep_rates`` is also used by ``bench/run.py`` (the combined benchmark). The simulator's kernels
are serial, so the sweep rate is a one-core figure whatever the numba thread count.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from framework.kitti.layout import default_root
from framework.lidar.cache import LidarCache
from framework.lidar.simulator import SimulatorParams, simulate_tracking_frame


def sweep_rates(sequence: int = 0, frames: int = 50, repeats: int = 1,
                params: SimulatorParams | None = None) -> list[float]:
    """Simulated sweeps per second of frames ``0..frames-1`` of ``sequence``, once per repeat.

    Frame 0 is simulated once first, outside the timing: it compiles (or loads) the numba kernels and
    builds the drive's static world, a one-off cost per process that a long run amortises.
    """
    root = default_root()
    params = params or SimulatorParams()
    simulate_tracking_frame(root, sequence, 0, params)
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        for frame in range(frames):
            simulate_tracking_frame(root, sequence, frame, params)
        rates.append(frames / (time.perf_counter() - start))
    return rates


def cache_mb_per_sweep(sequence: int = 0, sweeps: int = 10, params: SimulatorParams | None = None) -> tuple[float, int]:
    """Mean size in MB of a cached sweep (and how many were measured), in a throw-away cache."""
    root = default_root()
    with tempfile.TemporaryDirectory() as tmp:
        cache = LidarCache(tmp, params or SimulatorParams())
        for frame in range(sweeps):
            cache.sweep(root, sequence, frame)
        sizes = [p.stat().st_size for p in Path(tmp).rglob("*.bin")]
    return sum(sizes) / len(sizes) / 1e6, len(sizes)


def main(sequence: int = 0, frames: int = 50) -> None:
    params = SimulatorParams()
    (rate,) = sweep_rates(sequence, frames, 1, params)
    mb, n = cache_mb_per_sweep(sequence, 10, params)
    print(f"sequence {sequence:04d}: {rate:.1f} simulated sweeps/s on one core "
          f"({1000 / rate:.1f} ms per sweep, ±{params.sensor.azimuth_half_fov_deg:.0f}° window)")
    print(f"cache: {mb:.2f} MB per sweep (mean of {n})")


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:3]))
