"""Hard-negative mining for VoxelJones training (SPEC §4.4 step 1): background windows the coarse cascade passes.

Why a module of its own: mining is the one costly step of training (tens of millions of windows) and
has its own numba kernel, which mirrors the inference's grid scan (:mod:`.cascade`) on training frames.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from plugins.detectors.voxeljones import training_data as td
from plugins.detectors.voxeljones.booster import DEPTH, N_INTERNAL, model_arrays
from plugins.detectors.voxeljones.training_config import TrainingConfig
from plugins.detectors.voxeljones.training_samples import Frame

#: Mining grid: 72 × 72 voxels (9 m) around a centre; anchor offsets x 0..23, y 8..31 cover 3 m × 3 m in
#: 0.125 m steps, the anchor centre at ((x − 12)/8, (y − 20)/8) m in the rotated frame (as inference).
MINE_GRID, MINE_CENTRE, MINE_OFFSETS, MINE_Y0 = 72, 36, 24, 8
#: Largest distance [m] from a grid centre at which a point can land in the grid (its corner).
MINE_REACH = 4.5 * math.sqrt(2.0) + 1e-6


def mine_hard_negatives(frames: list[Frame], coarse_model: Mapping[str, NDArray], config: TrainingConfig,
                        grids_per_frame: int, limit: int, salt: int) -> tuple[NDArray[np.int32], int, int]:
    """Hard negatives: background windows that survive the coarse cascade, uniformly subsampled to ``limit``.

    Why windows on grids rather than random anchors: only ~0.1 % of background windows pass the
    coarse stage, so tens of millions must be scored. As at inference, one rotated 72 × 72 grid
    (random centre in the view, random angle in [0, π)) and its integral volume serve 576 anchor
    offsets × 2 directions (forward, backward), which makes a window cost a few box lookups. The
    windows are at the inference's own 0.125 m / grid-aligned positions, the distribution the fine
    stage meets. Windows whose centre is outside the view or within 1.75 m of a Car/Van are not
    negatives and are not counted. Survivors are re-voxelised at their poses with
    :func:`training_data.voxelise` (identical voxels, the anchor centre lies on a voxel boundary).

    Returns the kept columns, the number of valid windows scored and the number that survived.
    """
    splits, leaves = model_arrays(coarse_model)
    thresholds = np.ascontiguousarray(leaves[:, 8])
    off = (np.arange(MINE_OFFSETS) - 12) / td.VOXELS_PER_M
    du, dv = np.meshgrid(off, off, indexing="ij")  # rotated-frame anchor centres, (x, y − 8) offsets
    survivors: list[NDArray[np.int32]] = []
    scored = 0
    for fr in frames:
        rng = np.random.default_rng([config.seed, salt, fr.sequence, fr.frame])
        centres = td.random_anchors(grids_per_frame, np.zeros((0, 2)), rng)[:, :3]
        centres[:, 2] = rng.uniform(0.0, np.pi, len(centres))
        if len(centres) == 0:
            continue
        spec = fr.points.spec
        passed = np.zeros((len(centres), MINE_OFFSETS, MINE_OFFSETS, 2), dtype=np.bool_)
        mine_kernel(fr.points.xs, fr.points.ys, fr.points.hs, fr.points.start, spec.nx, spec.ny, spec.x0, spec.y0,
                     spec.tile, np.ascontiguousarray(centres), np.ascontiguousarray(splits),
                     np.ascontiguousarray(leaves), thresholds, passed)
        c, s = np.cos(centres[:, 2])[:, None, None], np.sin(centres[:, 2])[:, None, None]
        wx = centres[:, 0, None, None] + c * du - s * dv
        wy = centres[:, 1, None, None] + s * du + c * dv
        valid = (wx > td.VIEW_X[0]) & (wx < td.VIEW_X[1]) & (np.abs(wy) < np.minimum(
            td.VIEW_Y, td.VIEW_SLOPE * wx - td.VIEW_OFFSET))
        avoid = fr.labels.avoid
        for ax, ay in avoid:
            valid &= (wx - ax) ** 2 + (wy - ay) ** 2 > td.AVOID_DISTANCE**2
        scored += 2 * int(valid.sum())
        hit = passed & valid[..., None]
        g, i, j, d = np.nonzero(hit)
        if len(g) == 0:
            continue
        heading = centres[g, 2] + np.pi * d
        poses = np.column_stack([wx[g, i, j], wy[g, i, j], heading, np.zeros(len(g))])
        survivors.append(td.voxelise(fr.points, poses))
    hard = np.concatenate(survivors) if survivors else np.zeros((0, td.N_U, td.N_V), dtype=np.int32)
    n_survived = len(hard)
    if n_survived > limit:
        keep = np.sort(np.random.default_rng([config.seed, salt]).choice(n_survived, limit, replace=False))
        hard = hard[keep]
    return hard, scored, n_survived


@njit(cache=True, parallel=True)
def mine_kernel(xs: NDArray, ys: NDArray, hs: NDArray, start: NDArray, nx: int, ny: int, x0: float, y0: float,
                 tile: float, centres: NDArray, splits: NDArray, leaves: NDArray, thresholds: NDArray,
                 passed: NDArray) -> None:
    """``passed[g, x, y − 8, dir]`` = window (x, y, dir) of grid g survives every tree of ``splits``."""
    n_trees = splits.shape[0]
    reach2 = MINE_REACH * MINE_REACH
    for gi in prange(centres.shape[0]):
        cx, cy, th = centres[gi, 0], centres[gi, 1], centres[gi, 2]
        c, s = math.cos(th), math.sin(th)
        cols = np.zeros((MINE_GRID, MINE_GRID), dtype=np.int32)
        i_lo = max(int(math.floor((cx - MINE_REACH - x0) / tile)), 0)
        i_hi = min(int(math.floor((cx + MINE_REACH - x0) / tile)), nx - 1)
        j_lo = max(int(math.floor((cy - MINE_REACH - y0) / tile)), 0)
        j_hi = min(int(math.floor((cy + MINE_REACH - y0) / tile)), ny - 1)
        for i in range(i_lo, i_hi + 1):
            for j in range(j_lo, j_hi + 1):
                t = i * ny + j
                for p in range(start[t], start[t + 1]):
                    dx = xs[p] - cx
                    dy = ys[p] - cy
                    if dx * dx + dy * dy > reach2:
                        continue
                    gx = math.floor(td.VOXELS_PER_M * (c * dx + s * dy)) + MINE_CENTRE
                    gy = math.floor(td.VOXELS_PER_M * (c * dy - s * dx)) + MINE_CENTRE
                    if gx < 0 or gx >= MINE_GRID or gy < 0 or gy >= MINE_GRID:
                        continue
                    k = math.floor(td.VOXELS_PER_M * hs[p]) - 1
                    if k < 0 or k >= td.N_Z:
                        continue
                    cols[int(gx), int(gy)] |= np.int32(1) << np.int32(k)
        g = np.empty((MINE_GRID + 1, MINE_GRID + 1, td.N_Z + 1), dtype=np.int32)
        g[0, :, :] = 0
        g[:, 0, :] = 0
        g[:, :, 0] = 0
        for i in range(MINE_GRID):
            for j in range(MINE_GRID):
                col = cols[i, j]
                run = 0
                for k in range(td.N_Z):
                    run += (col >> k) & 1
                    g[i + 1, j + 1, k + 1] = run + g[i, j + 1, k + 1] + g[i + 1, j, k + 1] - g[i, j, k + 1]
        for x in range(MINE_OFFSETS):
            for yy in range(MINE_OFFSETS):
                y = yy + MINE_Y0
                for d in range(2):
                    score = 0.0
                    alive = True
                    for t in range(n_trees):
                        node = 0
                        for _ in range(DEPTH):
                            b = splits[t, node]
                            if d == 0:
                                u0, u1, v0, v1 = x + b[0], x + b[3], y + b[1], y + b[4]
                            else:
                                u0, u1, v0, v1 = x + td.N_U - b[3], x + td.N_U - b[0], y + td.N_V - b[4], \
                                    y + td.N_V - b[1]
                            present = td.box_count(g, u0, v0, b[2], u1, v1, b[5]) > 0
                            node = 2 * node + 1 if present else 2 * node + 2
                        score += leaves[t, node - N_INTERNAL]
                        if score < thresholds[t]:
                            alive = False
                            break
                    passed[gi, x, yy, d] = alive
