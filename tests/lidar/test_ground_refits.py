"""The supertile fit's early stop (a refit equal to a plane already scored) leaves every plane bit-identical."""

from __future__ import annotations

import numpy as np
import pytest

from framework.lidar.ground import (
    HIST_BIN,
    INLIER,
    MAX_BELOW,
    MIN_INLIERS,
    MIN_NORMAL_Z,
    N_PLANES,
    _fit_supertile,
    _initial_height,
    _seen,
)
from framework.lidar.plane_pca import pca_plane


def _all_passes(sub: np.ndarray) -> tuple[np.ndarray, float]:
    """The fit as it was before the early stop: every one of the N_PLANES passes, in plain Python."""
    a, b, c, d = 0.0, 0.0, 1.0, _initial_height(sub, HIST_BIN, INLIER)
    best, best_in, best_below = np.array([a, b, c, d]), 0, 0
    cov = np.empty((3, 3))
    for it in range(N_PLANES):
        h = a * sub[:, 0] + b * sub[:, 1] + c * sub[:, 2] - d
        below = int((h < -INLIER).sum())
        inl = sub[(h < INLIER) & (h > -INLIER)]
        if len(inl) > best_in:
            best, best_in, best_below = np.array([a, b, c, d]), len(inl), below
        if it == N_PLANES - 1 or len(inl) < 3:
            break
        sums = [0.0] * 9
        for x, y, z in inl:  # the kernel's summation order
            for q, v in enumerate((x, y, z, x * x, x * y, x * z, y * y, y * z, z * z)):
                sums[q] += v
        ok, a, b, c, d = pca_plane(len(inl), *sums, MIN_NORMAL_Z, cov)
        if not ok:
            break
    ratio = best_below / len(sub)
    return best, (best_in * (1.0 - ratio) if ratio < MAX_BELOW and best_in > MIN_INLIERS else -1.0)


@pytest.mark.parametrize("seed", range(6))
def test_early_stop_gives_the_planes_of_all_passes(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 400
    road = np.column_stack([rng.uniform(10, 16, n), rng.uniform(-3, 3, n), np.zeros(n)])
    road[:, 2] = -1.65 + 0.02 * road[:, 0] - 0.01 * road[:, 1] + rng.normal(0, 0.03 * (seed % 3), n)
    car = np.column_stack([rng.uniform(12, 14, 150), rng.uniform(0, 2, 150), rng.uniform(-1.5, 0.0, 150)])
    sub = np.ascontiguousarray(np.vstack([road, car]) if seed >= 3 else road)
    settings = np.zeros(11)
    settings[5:9] = HIST_BIN, INLIER, MIN_NORMAL_Z, MAX_BELOW
    out = np.empty(4)
    score = _fit_supertile(sub, settings, MIN_INLIERS, N_PLANES, out)
    plane, expected = _all_passes(sub)
    assert out.tobytes() == plane.tobytes()
    assert score == expected


def test_seen_looks_only_at_the_planes_scored_so_far() -> None:
    scored = np.array([[0.0, 0.0, 1.0, -1.6], [0.1, 0.0, 0.99, -1.5], [9.0, 9.0, 9.0, 9.0]])
    assert _seen(scored, 2, 0.1, 0.0, 0.99, -1.5)
    assert not _seen(scored, 2, 9.0, 9.0, 9.0, 9.0)  # row 2 is not scored yet
    assert not _seen(scored, 2, 0.1, 0.0, 0.99, -1.4)


def _numpy_initial_height(z: np.ndarray) -> float:
    """The authors' rule with numpy's own histogram (equal bins over [min z, max z], last bin closed)."""
    span = z.max() - z.min()
    n_bins = int(span / HIST_BIN) + 1
    if n_bins == 1:
        return min(z.max(), z.min() + INLIER)
    counts, _ = np.histogram(z, bins=n_bins)
    first = int(np.flatnonzero(2 * counts > counts.max())[0])
    return (first + 0.5) * (span / n_bins) + z.min()


@pytest.mark.parametrize("seed", range(12))
def test_initial_height_bins_points_as_numpy_histogram_does(seed: int) -> None:
    """A cluster on a bin edge, or one ulp either side, decides the height: it must land where numpy puts it."""
    rng = np.random.default_rng(seed)
    z = rng.uniform(-2.2, -2.2 + rng.uniform(0.7, 3.0), 60)
    zmin, span = z.min(), z.max() - z.min()
    n_bins = int(span / HIST_BIN) + 1
    edge = zmin + (1 + seed % (n_bins - 1)) * (span / n_bins)
    at = (edge, np.nextafter(edge, -np.inf), np.nextafter(edge, np.inf))[seed % 3]
    z = np.concatenate([z, np.full(100, at)])  # the fullest bin, the first above half of it
    sub = np.ascontiguousarray(np.column_stack([np.zeros_like(z), np.zeros_like(z), z]))
    assert _initial_height(sub, HIST_BIN, INLIER) == _numpy_initial_height(z)
