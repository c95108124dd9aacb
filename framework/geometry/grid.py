"""The BEV tile grid: the sensor region of the paper, shared by detectors, lidar code and trackers (SPEC §1.6).

Why a grid at all: PDFMHT keeps "untracked" vehicles as an expected count per 3 m × 3 m tile
(the occupancy grid), and both negative information (a viewed, empty tile) and the track-before-
detect subselection of SPEC §6 are expressed per tile. The same tiles are the region the paper's
detectors look at: VoxelJones runs its cascade tile by tile and only on the check tiles, the
sparse-lidar segmenter and mono3d read the per-tile ground planes, and the lidar visibility of
:mod:`framework.lidar.occlusion` is computed per check tile. Detectors, the lidar code and the
tracker must therefore agree on one tile ↔ metre mapping.

Why it lives in :mod:`framework.geometry` and not in a tracker plugin: it is geometry of the sensor
region, not a choice of one tracker, and the layering rule (``tests/framework/test_layering.py``)
is that framework code never imports a plugin and detector and tracker plugins never import each
other; so whatever both sides share is framework code. Every user builds the default
:class:`GridSpec` (no config key changes it), so it is not carried in
:class:`~framework.types.SequenceInfo`: a frozen value with the paper's defaults is all there is
to share.

Indexing: ``grid[i, j]`` is the tile with x ∈ [x0 + i·tile, x0 + (i+1)·tile) and
y ∈ [y0 + j·tile, y0 + (j+1)·tile), in the BEV frame of :mod:`framework.types` (x forward, y left,
origin at the camera). The authors' defaults (``gridstart = (-1, -16)`` tiles, ``gridlen = (20, 32)``)
cover x ∈ [-3, 57), y ∈ [-48, 48).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from framework.errors import ConfigError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True, slots=True)
class GridSpec:
    """Geometry of the tile grid (SPEC §1.6 "Grid"); hashable, so per-grid tables can be cached.

    Attributes
    ----------
    tile
        Tile side [m] (square tiles).
    x0, y0
        BEV position [m] of the rear-right corner of tile ``(0, 0)``.
    nx, ny
        Number of tiles along x (forward) and y (left).
    """

    tile: float = 3.0
    x0: float = -3.0
    y0: float = -48.0
    nx: int = 20
    ny: int = 32

    def __post_init__(self) -> None:
        if not self.tile > 0 or self.nx < 1 or self.ny < 1:
            raise ConfigError(f"grid: tile must be positive and nx, ny at least 1; got {self}")

    @property
    def shape(self) -> tuple[int, int]:
        """``(nx, ny)``."""
        return (self.nx, self.ny)

    def tile_of(self, xy: ArrayLike) -> IntArray:
        """Tile indices ``(N, 2)`` int64 of BEV positions ``xy (N, 2)``.

        Indices may lie outside ``[0, nx) × [0, ny)``; test them with :meth:`inside`. A position
        exactly on a tile edge belongs to the tile on its far side (floor), as in the authors' code.
        """
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        origin = np.array([self.x0, self.y0])
        return np.floor((xy - origin) / self.tile).astype(np.int64)

    def inside(self, idx: ArrayLike) -> BoolArray:
        """``(N,)`` True where tile indices ``idx (N, 2)`` lie on the grid."""
        idx = np.asarray(idx).reshape(-1, 2)
        return (idx[:, 0] >= 0) & (idx[:, 0] < self.nx) & (idx[:, 1] >= 0) & (idx[:, 1] < self.ny)

    def tile_centres(self) -> FloatArray:
        """``(nx, ny, 2)`` BEV position [m] of every tile centre."""
        cx = self.x0 + self.tile * (np.arange(self.nx) + 0.5)
        cy = self.y0 + self.tile * (np.arange(self.ny) + 0.5)
        out = np.empty((self.nx, self.ny, 2))
        out[:, :, 0] = cx[:, None]
        out[:, :, 1] = cy[None, :]
        return out


def check_tiles(spec: GridSpec, border: int = 2, min_far_x: float = 3.0) -> BoolArray:
    """``(nx, ny)`` True on the tiles the detectors observe and the tracker checks ("check tiles", SPEC §1.6).

    Why this rule: the authors' detectors see a ±45° cone in front of the car (camera field of
    view), and a 2-tile border of the grid is kept unobserved so that objects entering from the
    outside (occupancy padding value 1) are never tested against a detector there
    (``grnd2checkgrid``). A tile is kept when its index is at least ``border`` tiles from every grid
    edge (x indices 2..17, y 2..29 for the default grid), its far x edge exceeds its farther |y|
    edge, and its far x edge exceeds ``min_far_x`` metres. The default grid has 266 check tiles.
    """
    i = np.arange(spec.nx)
    j = np.arange(spec.ny)
    far_x = spec.x0 + spec.tile * (i + 1.0)
    y_lo = spec.y0 + spec.tile * j
    far_y = np.maximum(np.abs(y_lo), np.abs(y_lo + spec.tile))
    keep = (far_x[:, None] > far_y[None, :]) & (far_x[:, None] > min_far_x)
    in_border = np.zeros(spec.shape, dtype=bool)
    in_border[border : spec.nx - border, border : spec.ny - border] = True
    return keep & in_border


@lru_cache(maxsize=8)
def cached_check_tiles(spec: GridSpec) -> BoolArray:
    """Read-only :func:`check_tiles` with the default rule, computed once per spec (hot paths)."""
    out = check_tiles(spec)
    out.flags.writeable = False
    return out
