"""Ground-relative voxelisation and the integral volume of one check tile (SPEC §4.1).

Why per tile and per base angle: the trees test axis-aligned boxes in the car's own frame, so for
each of the 8 base angles a·π/16 the points around a tile are rotated into a 72 × 72 × 20 voxel
grid (9 m × 9 m around the tile centre, 0.125 m cubes, heights 0.125–2.625 m above the local
ground) and every box query becomes 8 lookups in that grid's integral volume.

Representation choices (ours, for speed; results are identical to a dense 0/1 voxel grid):

* a voxel column is a 20-bit mask (``int32`` per (x, y)), so filling the grid is one OR per point
  and the z prefix sums are only computed for occupied columns;
* the integral volume is built over *compressed* axes — only grid rows (x) and columns (y) that
  hold a point get a slice — and box bounds are ranked through two 73-entry maps
  (:func:`compress_axes`); counts are exactly those of the full 73 × 73 × 21 volume.

Points are prepared once per frame (:func:`point_layers`, :func:`group_points`): each is assigned to
its 3 m tile, its height above that tile's ground plane gives the voxel layer k = floor(8·height) − 1,
and only 0 ≤ k < 20 is kept, so ground and overhead points never reach the per-tile loops.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from plugins.detectors.voxeljones.model import G_Z, GRID_XY, GRID_Z

#: Voxels per metre.
VOXELS_PER_M = 8.0
#: Grid index of the tile centre.
GRID_CENTRE = GRID_XY // 2
#: Neighbour tiles each side whose points can land in a tile's grid (the grid's corners lie
#: 4.5·√2 ≈ 6.4 m from the centre, inside the 5 × 5 block of 3 m tiles).
NEIGHBOURS = 2


def prepare_points(points: NDArray, planes: NDArray, x0: float, y0: float, tile: float
                   ) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Keep points in the height band and sort them by tile (:func:`point_layers`, then :func:`group_points`).

    Parameters
    ----------
    points
        ``(M, ≥3)`` float64 BEV points (x forward, y left, z up).
    planes
        ``(nx, ny, 4)`` per-tile ground planes; height above ground = a·x + b·y + c·z − d.
    x0, y0, tile
        Grid origin and tile size [m].

    Returns
    -------
    xs, ys, ks
        Kept points' x, y [m] and voxel layer (0..19), grouped by tile in row-major tile order.
    start
        ``(nx·ny + 1,)`` int64: the points of tile (i, j) are ``start[i·ny + j] : start[i·ny + j + 1]``.
    """
    kept, code, counts, _ = point_layers(points, planes, x0, y0, tile, math.inf)
    return group_points(points, kept, code, counts, np.ones(planes.shape[0] * planes.shape[1], dtype=np.bool_))


@njit(cache=True)
def point_layers(points: NDArray, planes: NDArray, x0: float, y0: float, tile: float, min_height: float
                 ) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Each point's tile and voxel layer, and the number of points more than ``min_height`` above ground per tile.

    Returns ``kept (n,)`` int64, the indices (ascending) of the points in the grid and the height
    band (voxel layer k = floor(8·height) − 1, 0 ≤ k < 20); ``code (n,)`` int64, t·20 + k for
    such a point of tile t = i·ny + j; ``counts (nx·ny,)`` int64, kept points per tile; ``tall
    (nx, ny)`` float64, points of any height > ``min_height`` per tile (the track-before-detect
    "empty tile" test, SPEC §6; ``math.inf`` counts none).

    Why one pass for all: the subselected mode needs the tall counts to choose its tiles and the
    layers to voxelise them; both come from the same height above the same plane, and a pass over a
    120 000-point sweep costs as much as the two uses together. The kept points (about a third)
    and their tile counts let :func:`group_points` sort them in one pass over those alone.
    """
    nx, ny = planes.shape[0], planes.shape[1]
    m = points.shape[0]
    kept = np.empty(m, dtype=np.int64)
    code = np.empty(m, dtype=np.int64)
    counts = np.zeros(nx * ny, dtype=np.int64)
    tall = np.zeros((nx, ny))
    n = 0
    for p in range(m):
        x, y, z = points[p, 0], points[p, 1], points[p, 2]
        fi = math.floor((x - x0) / tile)
        fj = math.floor((y - y0) / tile)
        if fi < 0 or fi >= nx or fj < 0 or fj >= ny:
            continue
        i, j = int(fi), int(fj)
        h = planes[i, j, 0] * x + planes[i, j, 1] * y + planes[i, j, 2] * z - planes[i, j, 3]
        if h > min_height:
            tall[i, j] += 1.0
        k = math.floor(VOXELS_PER_M * h) - 1
        if k < 0 or k >= GRID_Z:
            continue
        kept[n] = p
        code[n] = (i * ny + j) * GRID_Z + int(k)
        counts[i * ny + j] += 1
        n += 1
    return kept[:n], code[:n], counts, tall


@njit(cache=True)
def group_points(points: NDArray, kept: NDArray, code: NDArray, counts: NDArray, needed: NDArray
                 ) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """The kept points of :func:`point_layers` in tiles ``needed (nx·ny,)``, grouped by tile.

    Returns ``xs, ys, ks, start`` as :func:`prepare_points`; tiles not needed hold no points. Why
    the choice: a tile's grid only reads the tiles within :data:`NEIGHBOURS` of it
    (:func:`gather_points`), so the subselected mode groups only those, in the same order.
    """
    n_tiles = needed.shape[0]
    start = np.zeros(n_tiles + 1, dtype=np.int64)
    for t in range(n_tiles):
        start[t + 1] = start[t] + (counts[t] if needed[t] else 0)
    fill = start[:-1].copy()
    n = start[-1]
    xs = np.empty(n)
    ys = np.empty(n)
    ks = np.empty(n, dtype=np.int64)
    for q in range(kept.shape[0]):
        c = code[q]
        t = c // GRID_Z
        if not needed[t]:
            continue
        f = fill[t]
        p = kept[q]
        xs[f], ys[f], ks[f] = points[p, 0], points[p, 1], c - t * GRID_Z
        fill[t] = f + 1
    return xs, ys, ks, start


def needed_tiles(tiles: NDArray, reach: int = NEIGHBOURS) -> NDArray:
    """``(nx·ny,)`` bool: the tiles within ``reach`` (Chebyshev) of a tile of ``tiles (nx, ny)``, flattened."""
    nx, ny = tiles.shape
    padded = np.zeros((nx + 2 * reach, ny + 2 * reach), dtype=bool)
    for di in range(2 * reach + 1):
        for dj in range(2 * reach + 1):
            padded[di:di + nx, dj:dj + ny] |= tiles
    return np.ascontiguousarray(padded[reach:reach + nx, reach:reach + ny]).reshape(-1)


#: Largest distance [m] from the tile centre at which a point can land in the grid (corner 4.5·√2).
REACH2 = (4.5 * math.sqrt(2.0) + 1e-6) ** 2


@njit(cache=True)
def gather_points(xs: NDArray, ys: NDArray, ks: NDArray, start: NDArray, nx: int, ny: int, ti: int, tj: int,
                  cx: float, cy: float, px: NDArray, py: NDArray, bits: NDArray) -> int:
    """Points of the 5 × 5 tiles around (ti, tj) that can reach its grid, relative to the tile centre.

    Done once per tile (not per angle): the disc of radius 4.5·√2 m holds about half the points of
    the 15 m × 15 m block, and the per-angle loop then touches only those. Writes ``px, py`` [m]
    and ``bits`` (1 << layer); returns their number.
    """
    n = 0
    for i in range(max(ti - NEIGHBOURS, 0), min(ti + NEIGHBOURS + 1, nx)):
        for j in range(max(tj - NEIGHBOURS, 0), min(tj + NEIGHBOURS + 1, ny)):
            t = i * ny + j
            for p in range(start[t], start[t + 1]):
                dx = xs[p] - cx
                dy = ys[p] - cy
                if dx * dx + dy * dy > REACH2:
                    continue
                px[n] = dx
                py[n] = dy
                bits[n] = np.int32(1) << np.int32(ks[p])
                n += 1
    return n


@njit(cache=True)
def fill_grid(px: NDArray, py: NDArray, bits: NDArray, n: int, cos_a: float, sin_a: float, masks: NDArray,
              cx: NDArray, cy: NDArray, cell: NDArray) -> int:
    """Fill ``masks (72, 72)`` int32 with the voxel columns of one tile at one base angle.

    A point p (relative to the tile centre) lands in grid x = floor(8·(cos·px + sin·py)) + 36,
    grid y = floor(8·(cos·py − sin·px)) + 36 (the grid's x axis points along the base angle);
    bit k of the column is set for its layer. ``masks`` must be all zero on entry (see
    :func:`clear_grid`). Also writes the rank maps ``cx``, ``cy`` of :func:`compress_axes`;
    ``cell`` is ``(n,)`` int64 scratch. Returns how many points landed (0 = empty grid).

    Why the rank maps here, and two loops: marking occupied rows and columns while filling (and
    clearing only the occupied rows afterwards) replaces two full 72 × 72 passes per grid, and
    computing every point's cell first lets the rotation vectorise; together 1.3× on the fill.
    """
    cx[:] = 0
    cy[:] = 0
    flat = masks.reshape(-1)
    c8, s8 = VOXELS_PER_M * cos_a, VOXELS_PER_M * sin_a
    for q in range(n):
        gx = math.floor(c8 * px[q] + s8 * py[q]) + GRID_CENTRE
        gy = math.floor(c8 * py[q] - s8 * px[q]) + GRID_CENTRE
        inside = gx >= 0 and gx < GRID_XY and gy >= 0 and gy < GRID_XY
        cell[q] = int(gx) * GRID_XY + int(gy) if inside else -1
    landed = 0
    for q in range(n):
        c = cell[q]
        if c >= 0:
            flat[c] |= bits[q]
            cx[c // GRID_XY + 1] = 1
            cy[c % GRID_XY + 1] = 1
            landed += 1
    for i in range(GRID_XY):
        cx[i + 1] += cx[i]
        cy[i + 1] += cy[i]
    return landed


@njit(cache=True)
def clear_grid(masks: NDArray, cx: NDArray) -> None:
    """Zero the occupied rows of ``masks`` (rank map ``cx``), leaving it all zero again."""
    for x in range(GRID_XY):
        if cx[x + 1] != cx[x]:
            masks[x, :] = 0


@njit(cache=True)
def compress_axes(masks: NDArray, cx: NDArray, cy: NDArray) -> None:
    """Rank maps of the occupied grid rows and columns: ``cx[x]`` = occupied x values below x (73 entries).

    With them a grid box [x0, x1) maps to the compressed range [cx[x0], cx[x1]) and holds the
    same voxels, so the integral volume only needs one slice per occupied x and one row per
    occupied y.
    """
    row_used = np.zeros(GRID_XY, np.bool_)
    col_used = np.zeros(GRID_XY, np.bool_)
    for x in range(GRID_XY):  # one pass marks both the occupied x rows and the occupied y columns
        for y in range(GRID_XY):
            if masks[x, y] != 0:
                row_used[x] = True
                col_used[y] = True
    cx[0] = 0
    cy[0] = 0
    for i in range(GRID_XY):
        cx[i + 1] = cx[i] + (1 if row_used[i] else 0)
        cy[i + 1] = cy[i] + (1 if col_used[i] else 0)


@njit(cache=True)
def build_integral(masks: NDArray, cx: NDArray, cy: NDArray, volume: NDArray, run: NDArray, cols: NDArray) -> int:
    """Integral volume of the voxel grid over compressed axes; returns its x stride.

    ``volume[X·sx + Y·21 + z]`` = occupied voxels in occupied grid rows of rank < X, occupied
    columns of rank < Y and layers < z, for X ≤ nX = cx[72], Y ≤ nY = cy[72], sx = (nY + 1)·21.
    ``volume`` is a flat int32 buffer of at least 73·73·21 cells; ``run`` is (21,) int32 scratch,
    ``cols`` (72,) int64 scratch.

    Why compressed: a typical grid has ~50 occupied columns (median on the real frames), so the
    compressed volume has ~10× fewer cells than the full 73 × 73 × 21 one. Counts are exact: a
    box query ranks its bounds through ``cx``/``cy``
    (:func:`plugins.detectors.voxeljones.cascade.score_windows`).

    Per occupied row x: ``run`` accumulates the column prefix counts along the occupied columns,
    and each row of the slice is the previous slice's row plus ``run`` (a short vectorised add).
    """
    ny = 0
    for y in range(GRID_XY):  # the occupied columns in order: rank r + 1 is column cols[r]
        if cy[y + 1] != cy[y]:
            cols[ny] = y
            ny += 1
    sx = (ny + 1) * G_Z
    volume[:sx] = 0
    xr = 0
    for x in range(GRID_XY):
        if cx[x + 1] == cx[x]:
            continue
        xr += 1
        base = xr * sx
        run[:] = 0
        volume[base:base + G_Z] = 0
        for yr in range(1, ny + 1):
            m = masks[x, cols[yr - 1]]
            if m != 0:
                c = 0
                for z in range(1, G_Z):
                    c += (m >> (z - 1)) & 1
                    run[z] += c
            r = base + yr * G_Z
            # separate views of the new row and the previous slice's row let LLVM vectorise the add
            # (indexing one array twice made it assume overlap): 1.5× on the whole build
            row = volume[r:r + G_Z]
            above = volume[r - sx:r - sx + G_Z]
            for z in range(G_Z):
                row[z] = above[z] + run[z]
    return sx
