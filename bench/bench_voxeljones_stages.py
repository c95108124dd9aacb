"""Where the VoxelJones tile time goes: cumulative stage runs of the tile loop, one core, this checkout.

Used by ``bench_voxeljones_profile.py --stages``. numba kernels have no clock inside, so the tile
loop is run five times per frame, each time stopping after one more stage: gather the points,
fill the voxel grids, build their integral volumes, score the coarse windows, score the fine ones
(= the whole tile), over every check tile or (``subselect``) the subselected mode's tiles. A first
full pass records which angles each tile processes (odd angles are skipped when no coarse window
passed), so every cut run does the same grids as the real one. A stage's cost is the difference of
two consecutive runs; the ground fit and the point preparation (layers, grouping) are timed
directly. Each figure is the per-frame minimum over the repeats, summed over frames, in ms per
frame.

:func:`_tile_stages` mirrors :func:`plugins.detectors.voxeljones.cascade._tile`; the last stage
checks itself against it (same output), so a drifted copy fails loudly instead of timing
something else.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit
from numpy.typing import NDArray

from framework.api import Calibration, FrameInputs
from framework.lidar.ground import fit_ground
from plugins.detectors.voxeljones.cascade import (
    ANGLE_STEP,
    DIRECTION_HEADING,
    N_ANGLES,
    N_COARSE_ANCHORS,
    coarse_windows,
    fine_windows,
    keep_tile_best,
    run_tiles,
    score_windows,
)
from plugins.detectors.voxeljones.detector import VoxelJones, VoxelJonesParams, model_points
from plugins.detectors.voxeljones.model import G_XY, G_Z, GRID_XY
from plugins.detectors.voxeljones.nms import EMPTY, TILE_SLOTS
from plugins.detectors.voxeljones.voxels import (
    build_integral,
    clear_grid,
    fill_grid,
    gather_points,
    group_points,
    needed_tiles,
    point_layers,
)

#: Stage names, in the order the runs add them.
STAGES = ("gather", "fill", "integral", "coarse", "fine")


@njit(cache=True)
def _tile_stages(xs: NDArray, ys: NDArray, ks: NDArray, start: NDArray, nx: int, ny: int, ti: int, tj: int,
                 cx: float, cy: float, grid_boxes: NDArray, leaves: NDArray, thresholds: NDArray, n_coarse: int,
                 masks: NDArray, volume: NDArray, px: NDArray, py: NDArray, bits: NDArray, out: NDArray,
                 stage: int, angles: NDArray) -> None:
    """The tile loop up to stage ``stage`` (index into :data:`STAGES`); ``angles (8,)`` which angles run.

    With ``stage`` = 4 it is the whole tile and writes ``angles`` (1 = processed); below, it reads it.
    """
    n_trees = leaves.shape[0]
    boxes = grid_boxes.reshape(-1, 6)
    run = np.zeros(G_Z, dtype=np.int32)
    cxr = np.zeros(G_XY, dtype=np.int64)
    cyr = np.zeros(G_XY, dtype=np.int64)
    cols = np.zeros(GRID_XY, dtype=np.int64)
    cell = np.empty(px.shape[0], dtype=np.int64)
    n_points = gather_points(xs, ys, ks, start, nx, ny, ti, tj, cx, cy, px, py, bits)
    c_ox, c_oy, c_dir = coarse_windows()
    n_cw = len(c_ox)
    coarse = np.full(n_cw, -50.0)
    f_ox = np.empty(n_cw * 16, dtype=np.int64)
    f_oy = np.empty(n_cw * 16, dtype=np.int64)
    f_dir = np.empty(n_cw * 16, dtype=np.int64)
    f_src = np.empty(n_cw * 16, dtype=np.int64)
    fine = np.empty(n_cw * 16)
    cand = np.full((N_ANGLES * N_COARSE_ANCHORS, 5), EMPTY)
    sx = 0
    full = stage == 4
    for a in range(N_ANGLES):
        if stage == 0:
            break
        theta = a * ANGLE_STEP
        ca, sa = math.cos(theta), math.sin(theta)
        even = a % 2 == 0
        if full:
            angles[a] = 1
            if not even:
                n_fine = 0
                for w in range(n_cw):
                    if coarse[w] > EMPTY:
                        n_fine += 1
                if n_fine == 0:
                    angles[a] = 0
                    continue
        elif angles[a] == 0:
            continue
        landed = fill_grid(px, py, bits, n_points, ca, sa, masks, cxr, cyr, cell) if n_points > 0 else 0
        if landed > 0:
            if stage >= 2:
                sx = build_integral(masks, cxr, cyr, volume, run, cols)
            clear_grid(masks, cxr)
        else:
            cxr[:] = 0
            cyr[:] = 0
        if stage < 3:
            continue
        if even:
            coarse[:] = 0.0
            score_windows(volume, cxr, cyr, sx, c_ox, c_oy, c_dir, n_cw, boxes, leaves, thresholds, 0, n_coarse,
                          coarse)
        if stage < 4:
            continue
        n_fine = fine_windows(coarse, c_ox, c_oy, c_dir, f_ox, f_oy, f_dir, f_src, fine)
        score_windows(volume, cxr, cyr, sx, f_ox, f_oy, f_dir, n_fine, boxes, leaves, thresholds, n_coarse, n_trees,
                      fine)
        for q in range(n_fine):
            c = f_src[q] // 4
            k = a * N_COARSE_ANCHORS + c
            if fine[q] > cand[k, 0]:
                cand[k, 0], cand[k, 1], cand[k, 2], cand[k, 3], cand[k, 4] = fine[q], a, f_ox[q], f_oy[q], f_dir[q]
    if full:
        keep_tile_best(cand, DIRECTION_HEADING, out)


@njit(cache=True)
def _run_stages(xs: NDArray, ys: NDArray, ks: NDArray, start: NDArray, nx: int, ny: int, tiles: NDArray,
                centres: NDArray, grid_boxes: NDArray, leaves: NDArray, thresholds: NDArray, n_coarse: int,
                stage: int, angles: NDArray) -> NDArray:
    """Every tile up to ``stage``, one thread; ``angles (K, 8)`` as in :func:`_tile_stages`."""
    k = tiles.shape[0]
    out = np.full((k, TILE_SLOTS, 5), EMPTY)
    masks = np.zeros((GRID_XY, GRID_XY), dtype=np.int32)
    volume = np.empty(G_XY * G_XY * G_Z, dtype=np.int32)
    n_pts = xs.shape[0]
    px = np.empty(n_pts)
    py = np.empty(n_pts)
    bits = np.empty(n_pts, dtype=np.int32)
    for q in range(k):
        _tile_stages(xs, ys, ks, start, nx, ny, tiles[q, 0], tiles[q, 1], centres[q, 0], centres[q, 1], grid_boxes,
                     leaves, thresholds, n_coarse, masks, volume, px, py, bits, out[q], stage, angles[q])
    return out


def _frame_stages(detector: VoxelJones, inputs: FrameInputs, calibration: Calibration,
                  priorities: NDArray | None) -> list[float]:
    """ns of: ground fit, point layers, point grouping, then each cumulative tile run (:data:`STAGES`).

    With ``priorities`` (20, 32) the tiles are the subselected mode's (:meth:`VoxelJones.select_tiles`
    with these priorities, less the empty tiles it skips), else every check tile.
    """
    detector.set_calibration(calibration)
    points = np.ascontiguousarray(model_points(inputs.lidar, calibration, detector.point_frame)[:, :3],
                                  dtype=np.float64)
    g = detector.grid
    t0 = time.process_time_ns()
    planes = np.ascontiguousarray(fit_ground(points, g))
    t1 = time.process_time_ns()
    *layers, tall = point_layers(points, planes, g.x0, g.y0, g.tile, 0.25 if priorities is not None else math.inf)
    t2 = time.process_time_ns()
    tiles = detector.check_tiles
    if priorities is not None:
        tiles = tiles & detector.select_tiles(inputs, priorities) & ~detector.empty_tiles(tall)
    t3 = time.process_time_ns()
    xs, ys, ks, start = group_points(points, *layers, needed_tiles(tiles))
    t4 = time.process_time_ns()
    index = np.argwhere(tiles).astype(np.int64)
    centres = np.column_stack([g.x0 + g.tile * (index[:, 0] + 0.5), g.y0 + g.tile * (index[:, 1] + 0.5)])
    m = detector.model
    angles = np.zeros((len(index), N_ANGLES), dtype=np.int64)
    args = (xs, ys, ks, start, g.nx, g.ny, index, centres, m.grid_boxes, m.leaves, m.thresholds, m.n_coarse)
    reference = run_tiles(*args, DIRECTION_HEADING, 1)
    if not np.array_equal(_run_stages(*args, 4, angles), reference):
        raise AssertionError("bench _tile_stages no longer mirrors cascade._tile: update it")
    times = [t1 - t0, t2 - t1, t4 - t3]
    for stage in range(len(STAGES)):
        s0 = time.process_time_ns()
        _run_stages(*args, stage, angles)
        times.append(time.process_time_ns() - s0)
    return times


def stage_profile(frames: list, repeats: int, subselect: bool = False) -> dict[str, float]:
    """ms per frame of ground, layers, group and each tile stage (per-frame minimum over ``repeats``), printed too.

    ``subselect``: the subselected mode's tiles (fixed random priorities per frame, as
    :mod:`bench_voxeljones_profile`); the tile choice itself is not timed here.
    """
    detector = VoxelJones(VoxelJonesParams(subselect=1 / 3 if subselect else 0.0))

    def priorities(inputs: FrameInputs) -> NDArray | None:
        return np.random.default_rng(1000 + inputs.frame).random((20, 32)) if subselect else None

    _frame_stages(detector, *frames[0], priorities(frames[0][0]))  # compile / load outside the timing
    best = None
    for _ in range(repeats):
        for q, (inputs, calibration) in enumerate(frames):
            t = np.array(_frame_stages(detector, inputs, calibration, priorities(inputs)), dtype=np.float64)
            if best is None:
                best = np.full((len(frames), len(t)), np.inf)
            best[q] = np.minimum(best[q], t)
    total = best.sum(axis=0) / len(frames) / 1e6
    cumulative = total[3:]
    out = {"ground": float(total[0]), "layers": float(total[1]), "group": float(total[2])}
    out |= {name: float(cumulative[i] - (cumulative[i - 1] if i else 0.0)) for i, name in enumerate(STAGES)}
    out["tiles"] = float(cumulative[-1])
    line = "  ".join(f"{k} {v:.2f}" for k, v in out.items())
    mode = "subselect" if subselect else "full"
    print(f"stages ms/frame ({len(frames)} frames, {mode}): {line}", flush=True)
    return out
