"""Non-maximum suppression of VoxelJones windows: per tile (≤ 4 kept) and global (SPEC §4.3).

Why two levels: within a tile the 8 base angles × 36 coarse anchors each leave their best window,
and neighbouring windows fire on the same car; a tile holds at most 4 cars' centres worth keeping
(3 m × 3 m), so a fixed 4-slot buffer per tile is enough and keeps the tile loop allocation-free.
Windows of neighbouring tiles can still see the same car, hence the global pass.

Overlap is the separating-axis test of two oriented rectangles with a *buffer*: they overlap when
on every one of the 4 box axes the projections overlap by at least ``buffer`` metres, i.e. they
interpenetrate by a margin rather than merely touch.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

#: Empty slot / no window (the cascade's "nothing found" score).
EMPTY = -30.0
#: Per-tile slots.
TILE_SLOTS = 4
#: Local NMS box (half length, half width) and buffer; centre-distance shortcuts (SPEC §4.3).
LOCAL_HALF_L, LOCAL_HALF_W, LOCAL_BUFFER = 2.0, 1.0, 0.5
LOCAL_NEAR = 1.6
LOCAL_FAR = 2.0 * math.sqrt(5.0) - 0.4
#: Global NMS buffer.
GLOBAL_BUFFER = 0.3


@njit(cache=True)
def _axis_overlap(nx: float, ny: float, dx: float, dy: float, h1: float, l1: float, w1: float,
                  h2: float, l2: float, w2: float) -> float:
    """Projected overlap [m] of two rectangles on the unit axis (nx, ny); d = centre offset."""
    r1 = l1 * abs(math.cos(h1) * nx + math.sin(h1) * ny) + w1 * abs(-math.sin(h1) * nx + math.cos(h1) * ny)
    r2 = l2 * abs(math.cos(h2) * nx + math.sin(h2) * ny) + w2 * abs(-math.sin(h2) * nx + math.cos(h2) * ny)
    return r1 + r2 - abs(dx * nx + dy * ny)


@njit(cache=True)
def rect_overlap(x1: float, y1: float, h1: float, l1: float, w1: float,
                 x2: float, y2: float, h2: float, l2: float, w2: float, buffer: float) -> bool:
    """True when the two rectangles overlap by at least ``buffer`` on all 4 of their axes."""
    dx, dy = x2 - x1, y2 - y1
    for h in (h1, h2):
        c, s = math.cos(h), math.sin(h)
        if _axis_overlap(c, s, dx, dy, h1, l1, w1, h2, l2, w2) < buffer:
            return False
        if _axis_overlap(-s, c, dx, dy, h1, l1, w1, h2, l2, w2) < buffer:
            return False
    return True


@njit(cache=True)
def local_overlap(x1: float, y1: float, h1: float, x2: float, y2: float, h2: float) -> bool:
    """The per-tile overlap rule: near centres always, far never, SAT with buffer 0.5 between."""
    d = math.hypot(x2 - x1, y2 - y1)
    if d < LOCAL_NEAR:
        return True
    if d > LOCAL_FAR:
        return False
    return rect_overlap(x1, y1, h1, LOCAL_HALF_L, LOCAL_HALF_W, x2, y2, h2, LOCAL_HALF_L, LOCAL_HALF_W, LOCAL_BUFFER)


@njit(cache=True)
def tile_nms(score: NDArray, x: NDArray, y: NDArray, heading: NDArray, slots: NDArray) -> None:
    """Keep at most 4 windows of one tile, in candidate order; ``slots (4,)`` int64 gets their indices (−1 empty).

    A candidate is dropped if an overlapping kept window scores at least as high; otherwise it
    removes the overlapping kept windows and takes the lowest slot if it beats it.
    """
    kept = np.full(TILE_SLOTS, EMPTY)
    slots[:] = -1
    for c in range(score.shape[0]):
        s = score[c]
        if s <= EMPTY:
            continue
        suppressed = False
        for k in range(TILE_SLOTS):
            if slots[k] >= 0 and kept[k] >= s and local_overlap(
                    x[slots[k]], y[slots[k]], heading[slots[k]], x[c], y[c], heading[c]):
                suppressed = True
                break
        if suppressed:
            continue
        for k in range(TILE_SLOTS):
            if slots[k] >= 0 and local_overlap(x[slots[k]], y[slots[k]], heading[slots[k]], x[c], y[c], heading[c]):
                slots[k] = -1
                kept[k] = EMPTY
        low = 0
        for k in range(1, TILE_SLOTS):
            if kept[k] < kept[low]:
                low = k
        if s > kept[low]:
            kept[low] = s
            slots[low] = c


@njit(cache=True)
def global_nms(bev: NDArray, score: NDArray, buffer: float) -> NDArray:
    """Indices kept by greedy NMS in descending score (stable on ties) with :func:`rect_overlap`."""
    order = np.argsort(-score, kind="mergesort")
    n = order.shape[0]
    alive = np.ones(n, dtype=np.bool_)
    keep = np.empty(n, dtype=np.int64)
    n_keep = 0
    for a in range(n):
        if not alive[a]:
            continue
        i = order[a]
        keep[n_keep] = i
        n_keep += 1
        reach = math.hypot(bev[i, 3], bev[i, 4])
        for b in range(a + 1, n):
            j = order[b]
            if not alive[b]:
                continue
            if math.hypot(bev[j, 0] - bev[i, 0], bev[j, 1] - bev[i, 1]) > reach + math.hypot(bev[j, 3], bev[j, 4]):
                continue
            if rect_overlap(bev[i, 0], bev[i, 1], bev[i, 2], bev[i, 3], bev[i, 4],
                            bev[j, 0], bev[j, 1], bev[j, 2], bev[j, 3], bev[j, 4], buffer):
                alive[b] = False
    return keep[:n_keep]
