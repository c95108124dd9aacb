"""Tile visibility: the probability that an object in a tile would be detected (SPEC §1.6, §1.11).

Why it matters: visibility drives both kinds of negative information in PDFMHT. A visible tile
that yields no detection loses occupancy (o ← o·(1 − v)), and a tracked object that is visible but
missed loses existence. An occluded tile must therefore have low visibility, or a car hidden
behind a truck would be deleted in a few frames. The authors compute it from the lidar point
cloud (``occlusion.py``); without lidar SPEC §1.11 falls back to a constant. This module holds the
two modes of ``tracker.visibility`` that need no lidar:

* ``constant``: :func:`constant_visibility`, the SPEC §1.11 fallback and the authors' code; the default;
* ``tracks``: :func:`track_visibility`, our addition (not in the authors' code): the constant,
  reduced by the line-of-sight shadows of the objects currently tracked, on flat ground with the
  sensor at the BEV origin. It restores the main effect of the lidar occlusion map (a car behind a
  tracked car is not expected to be seen) from information the tracker already has. It measured
  worse than ``constant`` with PointRCNN on scenes 10-20 (docs/pdfmht_vs_authors.md D1): the excuse
  it gives to missed objects keeps PointRCNN's sporadic false boxes behind cars alive.

The lidar mode is :func:`framework.lidar.occlusion.lidar_visibility`: it chains :mod:`framework.lidar`
(BEV transform, laser rings, ground planes, occlusion image) into the authors' per-tile visibility
(SPEC §1.6). It is framework code because it is a property of the sweep and the tile grid, not of
this tracker: the lidar check (:mod:`framework.lidar.tracking_stats`) measures it on real and
simulated sweeps alike, and framework code never imports a plugin.

Tiles outside the check set (:func:`framework.geometry.grid.check_tiles`) always get 0: the
detectors' output is only trusted there (SPEC §1.6 "Tiles outside the check set").
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from framework.geometry.grid import GridSpec, cached_check_tiles

FloatArray = NDArray[np.float64]

_TWO_PI = 2.0 * np.pi


def constant_visibility(spec: GridSpec, value: float = 1.0) -> FloatArray:
    """``(nx, ny)`` visibility ``value`` on the check tiles and 0 elsewhere (SPEC §1.11)."""
    return np.where(cached_check_tiles(spec), float(value), 0.0)


class _TileGeometry(NamedTuple):
    """Check tiles of one grid, in the order of ``np.nonzero(check)``."""

    flat: NDArray[np.int64]  # raveled (nx, ny) index of each check tile
    table: FloatArray  # (T, 6): bearing_lo, bearing_hi, 1 / (hi − lo), centre range, i, j


@lru_cache(maxsize=8)
def _tile_geometry(spec: GridSpec) -> _TileGeometry:
    """Bearing interval and centre range of every check tile (computed once per grid)."""
    check = cached_check_tiles(spec)
    i, j = np.nonzero(check)
    x_lo = spec.x0 + spec.tile * i
    y_lo = spec.y0 + spec.tile * j
    corners_x = np.stack([x_lo, x_lo, x_lo + spec.tile, x_lo + spec.tile], axis=1)
    corners_y = np.stack([y_lo, y_lo + spec.tile, y_lo, y_lo + spec.tile], axis=1)
    # check tiles lie in front of the sensor (x ≥ 3 m), so corner bearings never wrap at ±π
    if (corners_x <= 0).any():
        raise ValueError("track_visibility needs every check tile in front of the sensor (x > 0)")
    bearings = np.arctan2(corners_y, corners_x)
    lo = bearings.min(axis=1)
    hi = bearings.max(axis=1)
    centre_range = np.hypot(x_lo + 0.5 * spec.tile, y_lo + 0.5 * spec.tile)
    table = np.ascontiguousarray(np.stack([lo, hi, 1.0 / (hi - lo), centre_range, i, j], axis=1), dtype=np.float64)
    table.flags.writeable = False
    flat = (i * spec.ny + j).astype(np.int64)
    flat.flags.writeable = False
    return _TileGeometry(flat, table)


def track_visibility(
    spec: GridSpec,
    boxes: ArrayLike,
    weights: ArrayLike,
    visible: float = 1.0,
    min_visibility: float = 0.05,
) -> FloatArray:
    """``(nx, ny)`` visibility of mode ``tracks``: ``visible`` minus the shadows of tracked boxes.

    Model: flat ground, sensor at the BEV origin, every box an opaque wall as tall as the line of
    sight. Box ``k`` subtends the bearing interval of its 4 corners and hides everything in that
    interval beyond its farthest corner. A check tile is shadowed by box ``k`` over the fraction
    ``f_k`` of the tile's own bearing interval (from its 4 corners) that overlaps the box's,
    provided the tile centre is farther from the sensor than the box's farthest corner and the
    tile does not hold the box centre (an object does not hide itself). Shadows combine as
    independent blockers weighted by how sure we are the object is there::

        v = max(min_visibility, visible · Π_k (1 − w_k · f_k))   on check tiles, 0 elsewhere.

    Parameters
    ----------
    spec
        Tile geometry.
    boxes
        ``(K, 5)`` BEV boxes (x, y, heading, half_length, half_width) of the tracked objects.
    weights
        ``(K,)`` blocking weight of each box in [0, 1], normally its existence probability
        (values outside [0, 1] are clipped).
    visible
        Visibility of an unshadowed check tile (``tracker.constant_visibility``).
    min_visibility
        Floor of a shadowed check tile (``tracker.min_visibility``): a box is never a perfect
        wall (gaps, a taller sensor), and zero visibility would freeze the tile's occupancy.
        If ``visible`` is below it, the floor is ``visible`` (a shadow never raises visibility).

    Notes
    -----
    A box that contains the sensor (the host car, or a wildly wrong estimate) subtends more than
    a half-turn and casts no shadow. Bearings are measured relative to the box centre's bearing,
    so boxes behind or beside the sensor (bearing intervals across ±π) are handled; they cannot
    shadow check tiles in practice, which all lie in front.
    """
    geo = _tile_geometry(spec)
    boxes = np.ascontiguousarray(boxes, dtype=np.float64).reshape(-1, 5)
    weights = np.ascontiguousarray(weights, dtype=np.float64).reshape(-1)
    if len(weights) != len(boxes):
        raise ValueError(f"track_visibility: {len(boxes)} boxes but {len(weights)} weights")
    out = np.zeros(spec.nx * spec.ny)
    settings = np.array([spec.x0, spec.y0, spec.tile, visible, min(float(min_visibility), float(visible))])
    _shadow_kernel(boxes, weights, geo.table, geo.flat, settings, out)
    return out.reshape(spec.shape)


@njit(cache=True, error_model="numpy")
def _shadow_kernel(
    boxes: NDArray, weights: NDArray, tiles: NDArray, flat: NDArray, settings: NDArray, out: NDArray
) -> None:
    """Write the visibility of every check tile ``flat[t]`` into ``out`` (see :func:`track_visibility`).

    ``tiles`` is :attr:`_TileGeometry.table`; ``settings`` is (x0, y0, tile, visible, floor).
    """
    x0, y0, tile, visible, floor = settings[0], settings[1], settings[2], settings[3], settings[4]
    n_tiles = flat.shape[0]
    shade = np.full(n_tiles, visible)
    for k in range(boxes.shape[0]):
        weight = min(weights[k], 1.0)
        x, y, heading, half_l, half_w = boxes[k, 0], boxes[k, 1], boxes[k, 2], boxes[k, 3], boxes[k, 4]
        if not weight > 0.0 or not (math.isfinite(x + y + heading + half_l + half_w)):
            continue  # no weight, or a non-finite box: no shadow
        c = math.cos(heading)
        s = math.sin(heading)
        # the sensor inside the box → no meaningful shadow
        if abs(c * x + s * y) <= half_l and abs(s * x - c * y) <= half_w:
            continue
        centre_bearing = math.atan2(y, x)
        rel_lo = math.inf
        rel_hi = -math.inf
        far = 0.0
        for corner in range(4):
            sl = 1.0 if corner < 2 else -1.0
            sw = 1.0 if corner == 0 or corner == 3 else -1.0
            cx = x + sl * half_l * c - sw * half_w * s
            cy = y + sl * half_l * s + sw * half_w * c
            rel = math.atan2(cy, cx) - centre_bearing
            rel = (rel + math.pi) % _TWO_PI - math.pi
            rel_lo = min(rel_lo, rel)
            rel_hi = max(rel_hi, rel)
            far = max(far, math.hypot(cx, cy))
        box_lo = centre_bearing + rel_lo
        box_hi = centre_bearing + rel_hi
        # check tile bearings lie in (−π/2, π/2); bring the box interval (width < π) next to them
        if box_lo >= math.pi:
            box_lo -= _TWO_PI
            box_hi -= _TWO_PI
        elif box_hi < -math.pi:
            box_lo += _TWO_PI
            box_hi += _TWO_PI
        own_i = float(math.floor((x - x0) / tile))
        own_j = float(math.floor((y - y0) / tile))
        for t in range(n_tiles):
            overlap = min(tiles[t, 1], box_hi) - max(tiles[t, 0], box_lo)
            behind = tiles[t, 3] > far and not (tiles[t, 4] == own_i and tiles[t, 5] == own_j)
            if overlap > 0.0 and behind:
                shade[t] *= 1.0 - weight * min(overlap * tiles[t, 2], 1.0)
    for t in range(n_tiles):
        out[flat[t]] = max(shade[t], floor)
