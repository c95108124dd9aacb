"""The two-stage VoxelJones cascade over the check tiles of one frame (SPEC §4.3).

Why a cascade: almost every window is background, and the first 10 trees (at 0.5 m / π/8
spacing, "coarse") reject 99.8 % of them after a few box lookups each; only survivors are refined
with 20 more trees at 16 fine offsets (0.125 m / π/16). Per tile and base angle a = 0..7:

1. fill the 72 × 72 × 20 grid and its integral volume (:mod:`.voxels`);
2. for the 36 coarse anchors × 4 directions, the coarse score (trees ``0 .. n_coarse-1``) is
   computed at even a only; odd a reuses the score from a − 1, as the authors' code does;
3. windows whose coarse score passed (> −30) get the fine trees, starting from the coarse score,
   at fine offsets (x − 1 .. x + 2) × (y − 1 .. y + 2) of the *current* angle's grid; each coarse
   anchor keeps its best (score, offset, direction), initial best −30;
4. a tile keeps ≤ 4 windows by :func:`.nms.tile_nms`.

A rejection after tree t scores −50 + t. The tile loop runs in parallel (``prange``); each tile
writes only its own output rows, so the result does not depend on the thread schedule.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from plugins.detectors.voxeljones.model import G_XY, G_Z, GRID_XY
from plugins.detectors.voxeljones.nms import EMPTY, TILE_SLOTS, tile_nms
from plugins.detectors.voxeljones.voxels import build_integral, clear_grid, fill_grid, gather_points

#: Base angles per tile: a·π/16, a = 0..7; the 4 directions complete the circle.
N_ANGLES = 8
ANGLE_STEP = math.pi / 16
#: Coarse anchor grid offsets (grid x; grid y adds 8) and fine offsets around each.
COARSE = np.array([1, 5, 9, 13, 17, 21], dtype=np.int64)
N_COARSE_ANCHORS = len(COARSE) ** 2
#: Anchor centre relative to the tile, in the rotated frame: ((x − 12)/8, (y − 20)/8) m.
ANCHOR_X0, ANCHOR_Y0 = 12, 20
#: Heading of each direction relative to the base angle. Settled on the real frames (see
#: :mod:`plugins.detectors.voxeljones.detector`): the derived mapping, not the code's +π/2 / 3π/2.
DIRECTION_HEADING = np.array([0.0, math.pi, -math.pi / 2, math.pi / 2])
#: The authors' code reports θ_a + (dir mod 2)·π + (dir div 2)·π/2.
CODE_DIRECTION_HEADING = np.array([0.0, math.pi, math.pi / 2, 3 * math.pi / 2])
#: Output columns of :func:`run_tiles` per kept window.
OUT_SCORE, OUT_ANGLE, OUT_FX, OUT_FY, OUT_DIR = range(5)


@njit(cache=True)
def score_windows(volume: NDArray, cx: NDArray, cy: NDArray, sx: int, ox: NDArray, oy: NDArray, direction: NDArray,
                  n: int, boxes: NDArray, leaves: NDArray, thresholds: NDArray, t0: int, t1: int,
                  score: NDArray) -> None:
    """Add trees ``t0 .. t1-1`` to ``score[w]`` for windows w < n; a rejection after tree t scores −50 + t.

    Window w has anchor origin (ox[w], oy[w]) in the local grid and direction ``direction[w]``;
    ``boxes`` is the flat ``(4·T·7, 6)`` view of :attr:`Cascade.grid_boxes`. A box's bounds are
    ranked through the compressed-axis maps ``cx``/``cy`` (:mod:`.voxels`); an empty rank range
    means no occupied row or column inside it, so most absent boxes cost 2–4 lookups, and an
    empty grid (all-zero maps) needs no volume at all. Otherwise the count is the 8-corner
    inclusion–exclusion on the compressed integral volume.

    Why one call per batch of windows with the tree walk written out: as a per-window function,
    the reference counting of its array arguments cost 2–4× the window's own work.
    """
    n_trees = leaves.shape[0]
    for w in range(n):
        s = score[w]
        px, py = ox[w], oy[w]
        for t in range(t0, t1):
            base = (direction[w] * n_trees + t) * 7
            node = 0
            for _ in range(3):
                b = base + node
                present = False
                x0 = cx[px + boxes[b, 0]]
                x1 = cx[px + boxes[b, 3]]
                if x0 != x1:
                    y0 = cy[py + boxes[b, 1]]
                    y1 = cy[py + boxes[b, 4]]
                    if y0 != y1:
                        z0, z1 = boxes[b, 2], boxes[b, 5]
                        a0, a1 = x0 * sx, x1 * sx
                        b0, b1 = y0 * G_Z, y1 * G_Z
                        present = (volume[a1 + b1 + z1] - volume[a1 + b1 + z0] - volume[a1 + b0 + z1]
                                   + volume[a1 + b0 + z0] - volume[a0 + b1 + z1] + volume[a0 + b1 + z0]
                                   + volume[a0 + b0 + z1] - volume[a0 + b0 + z0]) > 0
                node = 2 * node + 1 if present else 2 * node + 2
            s += leaves[t, node - 7]
            if s < thresholds[t]:
                s = -50.0 + t
                break
        score[w] = s


@njit(cache=True)
def _tile(xs: NDArray, ys: NDArray, ks: NDArray, start: NDArray, nx: int, ny: int, ti: int, tj: int,
          cx: float, cy: float, grid_boxes: NDArray, leaves: NDArray, thresholds: NDArray, n_coarse: int,
          direction_heading: NDArray, masks: NDArray, volume: NDArray, px: NDArray, py: NDArray, bits: NDArray,
          out: NDArray) -> None:
    """All angles, anchors and directions of one tile; writes ``out (4, 5)`` rows (score −30 = empty).

    ``masks`` (all zero on entry and exit), ``volume``, ``px``, ``py``, ``bits`` are scratch reused
    across the tiles of one thread (a fresh 450 kB volume per tile costs page faults comparable to the tile's work).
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
    n_cand = N_ANGLES * N_COARSE_ANCHORS
    cand = np.full((n_cand, 5), EMPTY)
    sx = 0
    for a in range(N_ANGLES):
        theta = a * ANGLE_STEP
        ca, sa = math.cos(theta), math.sin(theta)
        even = a % 2 == 0
        n_fine = 0
        if not even:  # odd angles reuse the coarse scores of a − 1: only refine the survivors
            for w in range(n_cw):
                if coarse[w] > EMPTY:
                    n_fine += 1
            if n_fine == 0:
                continue
        landed = fill_grid(px, py, bits, n_points, ca, sa, masks, cxr, cyr, cell) if n_points > 0 else 0
        if landed > 0:
            sx = build_integral(masks, cxr, cyr, volume, run, cols)
            clear_grid(masks, cxr)
        else:
            cxr[:] = 0  # empty grid: every rank range is empty, no box holds a voxel
            cyr[:] = 0
        if even:
            coarse[:] = 0.0
            score_windows(volume, cxr, cyr, sx, c_ox, c_oy, c_dir, n_cw, boxes, leaves, thresholds, 0, n_coarse,
                          coarse)
        n_fine = fine_windows(coarse, c_ox, c_oy, c_dir, f_ox, f_oy, f_dir, f_src, fine)
        score_windows(volume, cxr, cyr, sx, f_ox, f_oy, f_dir, n_fine, boxes, leaves, thresholds, n_coarse, n_trees,
                      fine)
        # best (score, offset, direction) per coarse anchor, in window order (direction, then offset)
        for q in range(n_fine):
            c = f_src[q] // 4
            k = a * N_COARSE_ANCHORS + c
            if fine[q] > cand[k, 0]:
                cand[k, 0], cand[k, 1], cand[k, 2], cand[k, 3], cand[k, 4] = fine[q], a, f_ox[q], f_oy[q], f_dir[q]
    keep_tile_best(cand, direction_heading, out)


@njit(cache=True)
def coarse_windows() -> tuple[NDArray, NDArray, NDArray]:
    """The coarse windows' grid offsets and directions: anchor c = 6·i + j at (COARSE[i], COARSE[j] + 8), 4 each."""
    n_cw = N_COARSE_ANCHORS * 4
    c_ox = np.empty(n_cw, dtype=np.int64)
    c_oy = np.empty(n_cw, dtype=np.int64)
    c_dir = np.empty(n_cw, dtype=np.int64)
    for c in range(N_COARSE_ANCHORS):
        for d in range(4):
            c_ox[4 * c + d] = COARSE[c // 6]
            c_oy[4 * c + d] = COARSE[c % 6] + 8
            c_dir[4 * c + d] = d
    return c_ox, c_oy, c_dir


@njit(cache=True)
def fine_windows(coarse: NDArray, c_ox: NDArray, c_oy: NDArray, c_dir: NDArray, f_ox: NDArray, f_oy: NDArray,
                  f_dir: NDArray, f_src: NDArray, fine: NDArray) -> int:
    """Fill the fine windows of every coarse window that passed: 4 × 4 offsets, starting from its coarse score.

    Returns their number; ``f_src`` is the coarse window each came from.
    """
    n_fine = 0
    for w in range(len(c_ox)):
        if coarse[w] <= EMPTY:
            continue
        for fx in range(c_ox[w] - 1, c_ox[w] + 3):
            for fy in range(c_oy[w] - 1, c_oy[w] + 3):
                f_ox[n_fine], f_oy[n_fine], f_dir[n_fine], f_src[n_fine] = fx, fy, c_dir[w], w
                fine[n_fine] = coarse[w]
                n_fine += 1
    return n_fine


@njit(cache=True)
def keep_tile_best(cand: NDArray, direction_heading: NDArray, out: NDArray) -> None:
    """Write the ≤ 4 candidates the tile NMS keeps into ``out`` (empty rows score −30)."""
    n_cand = cand.shape[0]
    cx_loc = np.zeros(n_cand)
    cy_loc = np.zeros(n_cand)
    ch = np.zeros(n_cand)
    for k in range(n_cand):
        if cand[k, 0] > EMPTY:
            theta = cand[k, 1] * ANGLE_STEP
            u = (cand[k, 2] - ANCHOR_X0) / 8.0
            v = (cand[k, 3] - ANCHOR_Y0) / 8.0
            cx_loc[k] = math.cos(theta) * u - math.sin(theta) * v
            cy_loc[k] = math.sin(theta) * u + math.cos(theta) * v
            ch[k] = theta + direction_heading[int(cand[k, 4])]
    slots = np.empty(TILE_SLOTS, dtype=np.int64)
    tile_nms(cand[:, 0], cx_loc, cy_loc, ch, slots)
    for k in range(TILE_SLOTS):
        if slots[k] >= 0:
            out[k, :] = cand[slots[k]]
        else:
            out[k, :] = EMPTY


@njit(cache=True, parallel=True)
def run_tiles(xs: NDArray, ys: NDArray, ks: NDArray, start: NDArray, nx: int, ny: int, tiles: NDArray,
              centres: NDArray, grid_boxes: NDArray, leaves: NDArray, thresholds: NDArray, n_coarse: int,
              direction_heading: NDArray, n_chunks: int) -> NDArray:
    """``(K, 4, 5)`` kept windows (score, angle index, fine x, fine y, direction) of tiles ``tiles (K, 2)``.

    Tiles are split into ``n_chunks`` contiguous blocks run in parallel, each with its own
    scratch; every tile writes only its own rows, so the output is the same for any thread count.
    """
    k = tiles.shape[0]
    out = np.empty((k, TILE_SLOTS, 5))
    n_chunks = max(1, min(n_chunks, k))
    n_pts = xs.shape[0]
    for chunk in prange(n_chunks):
        masks = np.zeros((GRID_XY, GRID_XY), dtype=np.int32)
        volume = np.empty(G_XY * G_XY * G_Z, dtype=np.int32)
        px = np.empty(n_pts)
        py = np.empty(n_pts)
        bits = np.empty(n_pts, dtype=np.int32)
        for q in range(chunk * k // n_chunks, (chunk + 1) * k // n_chunks):
            _tile(xs, ys, ks, start, nx, ny, tiles[q, 0], tiles[q, 1], centres[q, 0], centres[q, 1], grid_boxes,
                  leaves, thresholds, n_coarse, direction_heading, masks, volume, px, py, bits, out[q])
    return out


def windows_to_bev(windows: NDArray, centres: NDArray, direction_heading: NDArray = DIRECTION_HEADING) -> NDArray:
    """``(N, 3)`` global x, y, heading of windows ``(N, 5)`` from tiles with centres ``(N, 2)``.

    The anchor centre ((fx − 12)/8, (fy − 20)/8) in the rotated frame is turned by θ_a and moved to
    the tile centre; heading = θ_a + the direction's offset, wrapped to [−π, π).
    """
    theta = windows[:, OUT_ANGLE] * ANGLE_STEP
    u = (windows[:, OUT_FX] - ANCHOR_X0) / 8.0
    v = (windows[:, OUT_FY] - ANCHOR_Y0) / 8.0
    c, s = np.cos(theta), np.sin(theta)
    heading = theta + direction_heading[windows[:, OUT_DIR].astype(np.int64)]
    heading = (heading + np.pi) % (2 * np.pi) - np.pi
    return np.column_stack([centres[:, 0] + c * u - s * v, centres[:, 1] + s * u + c * v, heading])
