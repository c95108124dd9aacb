"""Throughput of the exact box-overlap kernels (framework.geometry.iou) on a 50 × 50 matrix.

Why two scenes: in a KITTI-like frame most pairs are far apart and take the centre-distance fast
path, while a dense cluster forces polygon clipping for every pair; the two bound real use.

Run with ``python bench/bench_iou.py``; prints pairs per second (median of 5 runs), asserts nothing.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import numpy as np

from framework.geometry.iou import bev_intersection_matrix, bev_iou_matrix, bev_iou_pairs, giou3d_matrix, iou3d_matrix

N = 50
REPEATS = 200
RUNS = 5


def _boxes(rng: np.random.Generator, spread_x: float, spread_y: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``N`` car-sized boxes (about 4.2 × 1.8 × 1.6 m) with centres uniform over a spread."""
    bev = np.column_stack([
        rng.uniform(0, spread_x, N),
        rng.uniform(-spread_y / 2, spread_y / 2, N),
        rng.uniform(-np.pi, np.pi, N),
        rng.normal(2.1, 0.2, N),
        rng.normal(0.9, 0.05, N),
    ])
    return bev, rng.normal(-0.9, 0.1, N), rng.normal(0.8, 0.05, N)


def _pairs_per_second(call: Callable[[], object], pairs: int) -> float:
    call()  # compile or load the numba cache outside the timing
    times = []
    for _ in range(RUNS):
        start = time.perf_counter()
        for _ in range(REPEATS):
            call()
        times.append(time.perf_counter() - start)
    return pairs * REPEATS / statistics.median(times)


def _bench_scene(scene: str, a: tuple[np.ndarray, ...], b: tuple[np.ndarray, ...]) -> None:
    """Print pairs per second of every public function on one pair of box sets."""
    calls: dict[str, tuple[Callable[[], object], int]] = {
        "bev_intersection_matrix": (lambda: bev_intersection_matrix(a[0], b[0]), N * N),
        "bev_iou_matrix": (lambda: bev_iou_matrix(a[0], b[0]), N * N),
        "iou3d_matrix": (lambda: iou3d_matrix(*a, *b), N * N),
        "giou3d_matrix": (lambda: giou3d_matrix(*a, *b), N * N),
        "bev_iou_pairs": (lambda: bev_iou_pairs(a[0], b[0]), N),
    }
    for name, (call, pairs) in calls.items():
        print(f"{scene:<20}{name:<26}{_pairs_per_second(call, pairs):>14,.0f}")


def main() -> None:
    rng = np.random.default_rng(0)
    scenes = {"scattered 60×40 m": (60.0, 40.0), "clustered 2×2 m": (2.0, 2.0)}
    print(f"{N}×{N} matrix, {REPEATS} repeats, median of {RUNS} runs")
    print(f"{'scene':<20}{'function':<26}{'pairs/s':>14}")
    for scene, (sx, sy) in scenes.items():
        _bench_scene(scene, _boxes(rng, sx, sy), _boxes(rng, sx, sy))


if __name__ == "__main__":
    main()
