"""The camera update of PDFMHT (SPEC §1.8 steps 4–6): one stacked camera batch through the association.

:class:`CameraUpdate` and :class:`.multisensor.LaserUpdate` are the two implementations of
:class:`SensorUpdate`, so the tracker's ``step`` is one loop over (update, batch) pairs.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple, Protocol

import numpy as np
from numba import njit
from numpy.typing import NDArray

from framework.api import FrameInputs
from framework.geometry.grid import GridSpec
from plugins.trackers.pdfmht.association import Association, Measurements
from plugins.trackers.pdfmht.occupancy import OccupancyGrid
from plugins.trackers.pdfmht.params import PDFMHTParams
from plugins.trackers.pdfmht.slots import Slots


class FrameView(NamedTuple):
    """What the tracker learnt about this frame before any detection is used (SPEC §1.8 steps 1–3).

    ``live`` are the live slots, ``recycle`` the slots too uncertain to keep, ``tile_visibility``
    the (masked) tile visibility, ``centre``/``probs`` each live object's position over the tiles
    and ``object_visibility`` the ``(n_objects,)`` probability each object is in view.
    """

    live: NDArray
    recycle: NDArray
    tile_visibility: NDArray
    centre: NDArray
    probs: NDArray
    object_visibility: NDArray


class CameraBatch(NamedTuple):
    """All camera batches of a frame stacked: boxes ``(N, 5)``, probabilities, noise ``(N, 5, 5)``.

    Without genuity, detections at or below ``no_genuity_min_probability`` are already dropped (:meth:`PDFMHT.step`).
    """

    bev: NDArray
    probability: NDArray
    noise: NDArray
    outline: NDArray | None = None  # (N, 6) z, half height, image box (:mod:`.heights`), or None


class SensorUpdate(Protocol):
    """One sensor batch's association and updates of the objects."""

    def update(self, inputs: FrameInputs, view: FrameView, batch: Any) -> None:
        """Apply ``batch`` to the objects."""


@njit(cache=True)
def in_check_tiles(bev: NDArray, check: NDArray, x0: float, y0: float, tile: float) -> NDArray:
    """Detections whose centre lies in a check tile (the detector's mask, SPEC §1.8 step 7)."""
    out = np.zeros(bev.shape[0], np.bool_)
    for j in range(bev.shape[0]):
        i = int(math.floor((bev[j, 0] - x0) / tile))
        k = int(math.floor((bev[j, 1] - y0) / tile))
        if 0 <= i < check.shape[0] and 0 <= k < check.shape[1]:
            out[j] = check[i, k]
    return out


def check_tiles_of(check: NDArray, inputs: FrameInputs) -> NDArray:
    """The check tiles this frame, restricted to the detected tiles (track-before-detect, SPEC §6)."""
    return check if inputs.tile_mask is None else check & inputs.tile_mask


def _read_only(array: NDArray) -> NDArray:
    """``array`` as a read-only C-contiguous array (a view when it is one already).

    Why: numba compiles a kernel once per argument type, and a read-only, a writable and a broadcast
    (non-contiguous) covariance are three types. A batch arrives as any of them (read-only columns of a
    checked batch, fresh copies after the check-tile cut, PointRCNN's broadcast noise), so without this
    the association kernels were compiled four times on the first run (≈15 s of the README's first run).
    """
    array = np.ascontiguousarray(array)
    if array.flags.writeable:
        array = array.view()
        array.flags.writeable = False
    return array


class CameraUpdate:
    """Steps 4–6: keep detections in the check tiles, tag them with occupancy, negative information, association.

    ``range_bias`` set (by fusion, for frames with laser batches) compares each object as if at b·(x, y).
    After :meth:`update`, ``matched`` / ``matched_range`` are the matched slots and their detections' range.
    """

    def __init__(self, params: PDFMHTParams, spec: GridSpec, check: NDArray, occupancy: OccupancyGrid,
                 slots: Slots, association: Association) -> None:
        self.params, self.spec, self.check, self.occupancy = params, spec, check, occupancy
        self.slots, self.association = slots, association
        self.range_bias: NDArray | None = None
        self.matched = np.zeros(0, np.int64)
        self.matched_range = np.zeros(0)

    def update(self, inputs: FrameInputs, view: FrameView, batch: CameraBatch) -> None:
        """Steps 4–6 of SPEC §1.8 for the stacked camera batch."""
        z = self.tag(inputs, batch.bev, batch.probability, batch.noise, batch.outline)
        self.observe_and_recycle(view)
        slots, cols = self.association.update(z, view.object_visibility, self.range_bias)
        self.matched = slots
        if self.range_bias is not None:
            self.matched_range = np.hypot(z.bev[cols, 0], z.bev[cols, 1])

    def tag(self, inputs: FrameInputs, bev: NDArray, probability: NDArray, noise: NDArray,
            outline: NDArray | None = None) -> Measurements:
        """Step 4: keep detections in the (masked) check tiles, tagged with their tile's predicted occupancy."""
        keep = in_check_tiles(bev, check_tiles_of(self.check, inputs), self.spec.x0, self.spec.y0, self.spec.tile)
        if not keep.all():
            bev, probability, noise = bev[keep], probability[keep], noise[keep]
            outline = None if outline is None else outline[keep]
        bev, probability, noise = _read_only(bev), _read_only(probability), _read_only(noise)
        return Measurements(bev, probability, noise, self.occupancy.occupancy_at(bev), outline)

    def observe_and_recycle(self, view: FrameView) -> None:
        """Step 5: negative information o ← o·(1 − v), then recycled objects' mass back into the grid."""
        self.occupancy.observe(view.tile_visibility)
        recycle = view.recycle
        if recycle.any():
            r_idx = np.flatnonzero(recycle[view.live])
            self.occupancy.add_mass(view.centre[r_idx], view.probs[r_idx], self.slots.exist[view.live[r_idx]])
            self.slots.kill(np.flatnonzero(recycle))
