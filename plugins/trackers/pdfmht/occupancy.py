"""Occupancy grid: the expected number of *untracked* vehicles per tile (SPEC §1.6, §1.8 step 3, 8).

Why it exists: PDFMHT does not assume that a detection in an unseen place is as likely to be a new
car as one in a place that was just observed empty. The grid carries that prior: every step new
vehicles may enter (``entry``) and drift between neighbouring tiles (``kernel``), vehicles from
outside the grid flow in through the padding (``outer``), a tile that is viewed and shows nothing
loses occupancy in proportion to its visibility (negative information), and objects whose position
became too uncertain to track are "recycled" back into it (SPEC §1.2 "Recycling"). The value of a
detection's tile then sets the existence prior of a new object (SPEC §1.5, §1.7).

Fixed points of the per-step recursion o ← (0.95·o + 0.05)·(1 − v) on a uniform field are
0.05 / (1 − 0.95·(1 − v)) right after prediction: ≈ 0.05 for a tile always fully viewed, ≈ 0.15 at
v = 0.3, ≈ 0.51 at v = 0.05 and 1 for a tile never viewed (the initial value, "never observed").

The grid holds *values* (expected counts per tile), and re-orientation samples those values
bilinearly at the new tile centres, as the authors' ``cv2.warpAffine`` does. It is not
mass-conserving: a rotation or translation that is not a whole number of tiles smooths the field
slightly but does not redistribute counts. That is the authors' behaviour and is kept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from framework.api import ConfigError
from framework.geometry.grid import GridSpec

FloatArray = NDArray[np.float64]

_DEFAULT_KERNEL = ((0.01, 0.04, 0.01), (0.04, 0.75, 0.04), (0.01, 0.04, 0.01))


@dataclass(frozen=True, slots=True)
class OccupancyParams:
    """Constants of the occupancy grid (SPEC §1.6, authors' v2 values).

    Attributes
    ----------
    kernel
        Mixing kernel (odd × odd), applied as a correlation like the authors' ``mixGrid`` (the
        default is symmetric, so correlation and convolution agree). It sums to 0.95, so 5 % of the
        untracked vehicles leave per step.
    outer
        Occupancy assumed outside the grid while mixing (``occupancy_outer``): new objects enter
        from the grid edges. Also the border value of the re-orientation warp and the value
        :meth:`OccupancyGrid.occupancy_at` reports off the grid.
    entry
        Added to every tile per step (``occupancy_constant_add``).
    warp_distance
        The grid is warped only once the accumulated |x translation| of the ego motion exceeds
        this [m] (``occupancy_move_buffer``): warping every frame would blur the field by bilinear
        interpolation at 10 Hz.
    host_tiles
        Tiles zeroed after every prediction: the host car sits at ``(0, 15)`` and ``(0, 16)``.
    initial
        Value of every tile after :meth:`OccupancyGrid.reset` (1 = never observed).
    """

    kernel: tuple[tuple[float, ...], ...] = _DEFAULT_KERNEL
    outer: float = 1.0
    entry: float = 0.05
    warp_distance: float = 1.2
    host_tiles: tuple[tuple[int, int], ...] = ((0, 15), (0, 16))
    initial: float = 1.0

    def __post_init__(self) -> None:
        kernel = np.asarray(self.kernel, dtype=np.float64)
        if kernel.ndim != 2 or kernel.shape[0] % 2 == 0 or kernel.shape[1] % 2 == 0:
            raise ConfigError(f"occupancy kernel must be a 2-D odd × odd table; got shape {kernel.shape}")
        if not np.isfinite(kernel).all() or (kernel < 0).any():
            raise ConfigError("occupancy kernel must be finite and non-negative")
        if self.warp_distance < 0:
            raise ConfigError(f"occupancy warp_distance must be non-negative; got {self.warp_distance}")


@njit(cache=True)
def _predict_kernel(occ: NDArray, pad: NDArray, kernel: NDArray, entry: float, host: NDArray) -> None:
    """In place: occ ← correlate(occ, kernel, padding) + entry, then zero the host tiles.

    ``pad`` is ``(nx + 2hx, ny + 2hy)`` whose border already holds the outer value; only its
    interior is written here, so the correlation needs no bounds checks. Each tile sums
    entry + Σ_a Σ_b kernel[a, b]·pad[i + a, j + b] in that order; the loops run over a whole row
    of tiles (``j``) innermost so that the compiler vectorises across tiles (issue 17) without
    reordering any tile's own sum.
    """
    nx, ny = occ.shape
    kx, ky = kernel.shape
    hx, hy = kx // 2, ky // 2
    for i in range(nx):
        for j in range(ny):
            pad[i + hx, j + hy] = occ[i, j]
    row = np.empty(ny)
    for i in range(nx):
        for j in range(ny):
            row[j] = entry
        for a in range(kx):
            for b in range(ky):
                w = kernel[a, b]
                src = pad[i + a, b:b + ny]
                for j in range(ny):
                    row[j] += w * src[j]
        for j in range(ny):
            occ[i, j] = row[j]
    for h in range(host.shape[0]):
        occ[host[h, 0], host[h, 1]] = 0.0


@njit(cache=True)
def _reorient_kernel(
    acc: NDArray, ego: NDArray, occ: NDArray, buf: NDArray, geometry: NDArray, warp_distance: float, border: float
) -> int:
    """Accumulate ``ego``'s 2-D part into ``acc``; warp ``occ`` and reset ``acc`` past the distance.

    ``geometry`` is (x0, y0, tile). Returns 1 when warped, 0 when not, −1 for a non-finite ``ego``
    (nothing changed).
    """
    for r in range(4):
        for q in range(4):
            if not math.isfinite(ego[r, q]):
                return -1
    new = np.empty((3, 3))
    for r in range(3):
        er = 3 if r == 2 else r  # 2-D part of the 4 × 4: rows and columns 0, 1, 3
        for q in range(3):
            new[r, q] = ego[er, 0] * acc[0, q] + ego[er, 1] * acc[1, q] + ego[er, 3] * acc[2, q]
    for r in range(3):
        for q in range(3):
            acc[r, q] = new[r, q]
    if abs(acc[0, 2]) <= warp_distance:
        return 0
    # inverse of the affine map old metres → new metres
    a00, a01, a10, a11 = acc[0, 0], acc[0, 1], acc[1, 0], acc[1, 1]
    det = a00 * a11 - a01 * a10
    r00, r01, r10, r11 = a11 / det, -a01 / det, -a10 / det, a00 / det
    t0 = -(r00 * acc[0, 2] + r01 * acc[1, 2])
    t1 = -(r10 * acc[0, 2] + r11 * acc[1, 2])
    # new index i' has centre p' = o + tile·(i' + ½); the old index of p = R⁻¹p' + t⁻¹ is
    # (p − o)/tile − ½, i.e. old = R⁻¹·i' + R⁻¹·shift + t⁻¹/tile − shift with shift = o/tile + ½
    x0, y0, tile = geometry[0], geometry[1], geometry[2]
    sx = x0 / tile + 0.5
    sy = y0 / tile + 0.5
    b0 = r00 * sx + r01 * sy + t0 / tile - sx
    b1 = r10 * sx + r11 * sy + t1 / tile - sy
    nx, ny = occ.shape
    for i in range(nx):
        for j in range(ny):
            fi = r00 * i + r01 * j + b0
            fj = r10 * i + r11 * j + b1
            i0 = math.floor(fi)
            j0 = math.floor(fj)
            wi = fi - i0
            wj = fj - j0
            i1 = i0 + 1
            j1 = j0 + 1
            in_i0 = 0 <= i0 < nx
            in_i1 = 0 <= i1 < nx
            in_j0 = 0 <= j0 < ny
            in_j1 = 0 <= j1 < ny
            v00 = occ[i0, j0] if in_i0 and in_j0 else border
            v01 = occ[i0, j1] if in_i0 and in_j1 else border
            v10 = occ[i1, j0] if in_i1 and in_j0 else border
            v11 = occ[i1, j1] if in_i1 and in_j1 else border
            buf[i, j] = (1.0 - wi) * ((1.0 - wj) * v00 + wj * v01) + wi * ((1.0 - wj) * v10 + wj * v11)
    for i in range(nx):
        for j in range(ny):
            occ[i, j] = buf[i, j]
    for r in range(3):
        for q in range(3):
            acc[r, q] = 1.0 if r == q else 0.0
    return 1


@njit(cache=True)
def _advance_kernel(acc: NDArray, ego: NDArray, occ: NDArray, buf: NDArray, geometry: NDArray, warp_distance: float,
                    border: float, pad: NDArray, kernel: NDArray, entry: float, host: NDArray) -> int:
    """:func:`_reorient_kernel` then, unless ``ego`` is not finite (−1, nothing changed), :func:`_predict_kernel`."""
    status = _reorient_kernel(acc, ego, occ, buf, geometry, warp_distance, border)
    if status >= 0:
        _predict_kernel(occ, pad, kernel, entry, host)
    return status


@njit(cache=True)
def _lookup_kernel(xy: NDArray, occ: NDArray, geometry: NDArray, outer: float, out: NDArray) -> None:
    """out[n] = occ of the tile holding xy[n], ``outer`` off the grid."""
    nx, ny = occ.shape
    x0, y0, tile = geometry[0], geometry[1], geometry[2]
    for n in range(xy.shape[0]):
        fi = math.floor((xy[n, 0] - x0) / tile)
        fj = math.floor((xy[n, 1] - y0) / tile)
        if 0 <= fi < nx and 0 <= fj < ny:
            out[n] = occ[fi, fj]
        else:
            out[n] = outer


@njit(cache=True)
def _observe_kernel(occ: NDArray, v: NDArray) -> None:
    """occ ← occ·(1 − v), tile by tile (one call instead of two numpy passes)."""
    for i in range(occ.shape[0]):
        for j in range(occ.shape[1]):
            occ[i, j] *= 1.0 - v[i, j]


@njit(cache=True)
def _add_mass_kernel(occ: NDArray, centre: NDArray, probs: NDArray, mass: NDArray) -> None:
    """occ[window_k] += probs[k] · mass[k] for the 5 × 5 window around ``centre[k]``, clipped."""
    nx, ny = occ.shape
    half_x = probs.shape[1] // 2
    half_y = probs.shape[2] // 2
    for k in range(centre.shape[0]):
        for a in range(probs.shape[1]):
            ii = centre[k, 0] + a - half_x
            if ii < 0 or ii >= nx:
                continue
            for b in range(probs.shape[2]):
                jj = centre[k, 1] + b - half_y
                if 0 <= jj < ny:
                    occ[ii, jj] += probs[k, a, b] * mass[k]


class OccupancyGrid:
    """Expected count of untracked vehicles per tile, with the per-step operations of SPEC §1.8.

    Order within a frame (SPEC §1.8): :meth:`reorient` and :meth:`predict` (step 3), tag detections
    with :meth:`occupancy_at` (step 7), :meth:`observe` (step 8); :meth:`add_mass` for recycled
    objects (SPEC §1.2, after object prediction).

    Parameters
    ----------
    spec
        Tile geometry.
    params
        Constants; the defaults are the authors'.
    """

    def __init__(self, spec: GridSpec | None = None, params: OccupancyParams | None = None) -> None:
        self.spec = spec if spec is not None else GridSpec()
        self.params = params if params is not None else OccupancyParams()
        self._kernel = np.ascontiguousarray(self.params.kernel, dtype=np.float64)
        host = np.array(self.params.host_tiles, dtype=np.int64).reshape(-1, 2)
        if len(host) and not (
            ((host[:, 0] >= 0) & (host[:, 0] < self.spec.nx) & (host[:, 1] >= 0) & (host[:, 1] < self.spec.ny)).all()
        ):
            raise ConfigError(f"occupancy host tiles {self.params.host_tiles} lie outside the grid")
        self._host = host
        self._occ = np.empty(self.spec.shape, dtype=np.float64)
        self._buf = np.empty(self.spec.shape, dtype=np.float64)
        hx, hy = self._kernel.shape[0] // 2, self._kernel.shape[1] // 2
        self._pad = np.full((self.spec.nx + 2 * hx, self.spec.ny + 2 * hy), float(self.params.outer))
        self._geometry = np.array([self.spec.x0, self.spec.y0, self.spec.tile], dtype=np.float64)
        self._accumulated = np.eye(3)
        # the scalar constants of the kernels, as floats once (the parameters are frozen)
        self._warp_distance = float(self.params.warp_distance)
        self._outer = float(self.params.outer)
        self._entry = float(self.params.entry)
        self.reset()

    def reset(self) -> None:
        """Forget everything: every tile back to ``initial`` (never observed), no pending ego motion.

        Call at the start of every sequence. The authors never reset the grid or its transform
        accumulator between scenes (SPEC §1.6 "Quirk"), so each scene started with the previous
        scene's occupancy warped by an unrelated pose difference. That is a bug, fixed here.
        """
        self._occ.fill(self.params.initial)
        self._accumulated[:, :] = np.eye(3)

    @property
    def values(self) -> FloatArray:
        """``(nx, ny)`` float64 read-only view of the occupancy (it changes with the grid)."""
        view = self._occ.view()
        view.flags.writeable = False
        return view

    @property
    def pending_motion(self) -> FloatArray:
        """``(3, 3)`` copy of the accumulated 2-D ego transform not yet applied to the grid."""
        return self._accumulated.copy()

    def reorient(self, ego: ArrayLike) -> bool:
        """Accumulate one frame's ego motion; warp the grid once it has moved far enough.

        Parameters
        ----------
        ego
            ``(4, 4)`` BEV transform from the previous frame into this one
            (:attr:`framework.types.FrameInputs.ego_from_previous`). Its 2-D part (rows and columns
            0, 1, 3) is left-multiplied onto the accumulator, as in the authors' ``track.py``.

        Returns
        -------
        bool
            True when the grid was warped (accumulated |x translation| > ``warp_distance``,
            SPEC §1.6 step 1). The warp samples the old grid bilinearly at the pre-image of every
            new tile centre, with ``outer`` outside the old grid, and resets the accumulator.
            Interpretation: tile *centres* are mapped, whereas the authors' warpAffine maps tile
            corners as if they were pixel centres, which shifts the field by (R − I)·(½, ½) tile
            under rotation (≈ 4 cm per degree); for translations both agree.
        """
        ego = np.ascontiguousarray(ego, dtype=np.float64)
        if ego.shape != (4, 4):
            raise ValueError(f"ego transform must be a (4, 4) array; got shape {ego.shape}")
        status = _reorient_kernel(self._accumulated, ego, self._occ, self._buf, self._geometry,
                                  float(self.params.warp_distance), float(self.params.outer))
        if status < 0:
            raise ValueError("ego transform contains NaN or infinity")
        return bool(status)

    def advance(self, ego: NDArray) -> bool:
        """:meth:`reorient` then :meth:`predict` in one call (the tracker's step 2); ``ego`` a C-ordered float64
        ``(4, 4)`` (as :attr:`framework.types.FrameInputs.ego_from_previous`). Returns whether the grid was warped."""
        if not (isinstance(ego, np.ndarray) and ego.dtype == np.float64 and ego.flags.c_contiguous):
            ego = np.ascontiguousarray(ego, dtype=np.float64)
        if ego.shape != (4, 4):
            raise ValueError(f"ego transform must be a (4, 4) array; got shape {ego.shape}")
        status = _advance_kernel(self._accumulated, ego, self._occ, self._buf, self._geometry, self._warp_distance,
                                 self._outer, self._pad, self._kernel, self._entry, self._host)
        if status < 0:
            raise ValueError("ego transform contains NaN or infinity")
        return bool(status)

    def predict(self) -> None:
        """Mix neighbouring tiles, add the entry rate and zero the host tiles (SPEC §1.6 steps 2–4)."""
        _predict_kernel(self._occ, self._pad, self._kernel, float(self.params.entry), self._host)

    def occupancy_at(self, xy: ArrayLike) -> FloatArray:
        """``(N,)`` occupancy of the tiles holding BEV positions ``xy (N, 2)``; ``outer`` off the grid.

        ``xy`` may have more columns (boxes ``(N, 5)``): only x and y are read, so no copy is made.

        Used to tag detections with the predicted occupancy of their tile (SPEC §1.6 step 5), which
        sets the existence prior of the object a detection would start.
        """
        xy = np.ascontiguousarray(xy, dtype=np.float64)
        if xy.ndim != 2 or xy.shape[1] < 2:
            xy = xy.reshape(-1, 2)
        out = np.empty(len(xy))
        _lookup_kernel(xy, self._occ, self._geometry, float(self.params.outer), out)
        return out

    def observe(self, tile_visibility: ArrayLike) -> None:
        """Negative information: o ← o·(1 − v) per tile (SPEC §1.6 step 6, §1.8 step 8).

        ``tile_visibility (nx, ny)`` is the probability that an object in the tile would have been
        detected, already multiplied by any detector tile mask (SPEC §6). Call it after tagging the
        detections, so that a detection sees the occupancy *before* its own frame's evidence.
        """
        v = np.asarray(tile_visibility, dtype=np.float64)
        if v.shape != self._occ.shape:
            raise ValueError(f"tile visibility must have shape {self._occ.shape}; got {v.shape}")
        _observe_kernel(self._occ, v)

    def assign(self, values: ArrayLike) -> None:
        """Overwrite every tile (the fused tracker's laser grid applies its own evidence rule, SPEC §5.3)."""
        v = np.asarray(values, dtype=np.float64)
        if v.shape != self._occ.shape or not np.isfinite(v).all() or (v < 0).any():
            raise ValueError(f"occupancy values must be finite, non-negative, shape {self._occ.shape}")
        self._occ[:, :] = v

    def add_mass(self, tile_idx: ArrayLike, probs: ArrayLike, mass: ArrayLike) -> None:
        """Return recycled objects to the grid (SPEC §1.2 "Recycling", §1.6 step 7).

        Parameters
        ----------
        tile_idx
            ``(K, 2)`` int centre tile of each object (from
            :func:`plugins.trackers.pdfmht.subgrid.gaussian_to_subgrid`).
        probs
            ``(K, 5, 5)`` each object's position distribution over the tiles around its centre.
        mass
            ``(K,)`` what each object contributes, normally its existence probability.

        Window tiles outside the grid are dropped (their share of the mass leaves the grid).
        """
        idx = np.ascontiguousarray(tile_idx, dtype=np.int64).reshape(-1, 2)
        probs = np.ascontiguousarray(probs, dtype=np.float64)
        mass = np.ascontiguousarray(mass, dtype=np.float64).reshape(-1)
        if probs.ndim != 3 or probs.shape[0] != len(idx) or len(mass) != len(idx):
            raise ValueError(f"add_mass: {len(idx)} tiles, probs {probs.shape}, mass {mass.shape}")
        if len(idx):
            _add_mass_kernel(self._occ, idx, probs, mass)
