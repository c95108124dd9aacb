"""What PDFMHT reports beside its bird's-eye-view state: each object's height and image box (issue 18).

Why: PDFMHT filters x, y, heading and the half sizes (SPEC §1.2) and nothing vertical, yet KITTI text
output (and the standard KITTI 2-D evaluation) wants a centre height, a height and a 2-D image box per row.
They come from the associated detections, in the slot field ``Slots.outline`` (z, half height, x1, y1,
x2, y2): at birth the detection's values; on every match a running filter over the matched detections for
the heights (``GAIN``: each match moves them halfway to the detection, which averages out PointRCNN's
frame-to-frame height jitter within a few frames) and the detection's own image box (the one box the
image shows); while missed they are kept. None of it feeds back into the filter or the association, so
the paper evaluation (BEV) cannot change.

One numba call per update (:func:`observe_kernel`): no per-object Python loop on the per-frame path.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from framework.api import Boxes

#: Weight of a matched detection's height in the running filter.
GAIN = 0.5


_NONE = np.zeros(0)
_NO_BOXES = np.zeros((0, 4))


@njit(cache=True)
def _outline(n: int, z: NDArray, half_height: NDArray, bbox2d: NDArray) -> NDArray:
    out = np.full((n, 6), np.nan)
    for i in range(z.shape[0]):
        out[i, 0], out[i, 1] = z[i], half_height[i]
    for i in range(bbox2d.shape[0]):
        for j in range(4):
            out[i, 2 + j] = bbox2d[i, j]
    return out


def detection_outline(boxes: Boxes, bbox2d: NDArray | None) -> NDArray | None:
    """``(N, 6)`` z, half height, image box of stacked detections (NaN where missing); None when all missing."""
    if not boxes.has_height and bbox2d is None:
        return None
    tall = boxes.has_height
    return _outline(len(boxes), boxes.z if tall else _NONE, boxes.half_height if tall else _NONE,
                    _NO_BOXES if bbox2d is None else bbox2d)


@njit(cache=True)
def observe_kernel(outline: NDArray, slots: NDArray, measured: NDArray, cols: NDArray, born: bool) -> None:
    """In place: slot ``slots[i]`` observed detection row ``cols[i]`` of ``measured`` (born: take it as is).

    Heights: the detection's at birth or when the slot had none, else ``old + GAIN·(new − old)``; the image
    box: the detection's. A NaN measurement keeps the slot's value.
    """
    for i in range(slots.shape[0]):
        k, d = slots[i], cols[i]
        for j in range(6):
            new = measured[d, j]
            if born:
                outline[k, j] = new
            elif not np.isnan(new):
                old = outline[k, j]
                outline[k, j] = new if (j >= 2 or np.isnan(old)) else old + GAIN * (new - old)


def observe(outline: NDArray, slots: NDArray, measured: NDArray | None, cols: NDArray, born: bool = False) -> None:
    """:func:`observe_kernel` when the batch has any outline (``measured`` not None) and there are pairs."""
    if measured is not None and len(slots):
        observe_kernel(outline, slots, measured, cols, born)


@njit(cache=True)
def _reported(outline: NDArray, rows: NDArray) -> tuple[NDArray, NDArray, NDArray, bool, bool]:
    n = rows.shape[0]
    z, hh, boxes = np.empty(n), np.empty(n), np.empty((n, 4))
    all_heights, any_box = n > 0, False
    for i in range(n):
        k = rows[i]
        z[i], hh[i] = outline[k, 0], outline[k, 1]
        all_heights = all_heights and not (np.isnan(z[i]) or np.isnan(hh[i]))
        box = outline[k, 2:]
        if np.isnan(box).any():
            boxes[i] = np.nan
        else:
            boxes[i] = box
            any_box = True
    return z, hh, boxes, all_heights, any_box


def reported_outline(outline: NDArray, rows: NDArray) -> tuple[NDArray | None, NDArray | None, NDArray | None]:
    """``(z, half_height, bbox2d)`` of reported ``rows``: heights only when every row has them, boxes when any."""
    z, hh, boxes, all_heights, any_box = _reported(outline, rows)
    return (z if all_heights else None), (hh if all_heights else None), (boxes if any_box else None)
