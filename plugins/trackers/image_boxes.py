"""The detections' 2-D image boxes, stacked as the trackers stack the detections, and kept per track.

Why: the KITTI text output carries a 2-D box per row (issue 18), and the standard KITTI 2-D evaluation
scores it. The box a tracker can vouch for is its associated detection's (``Detections.extras["bbox2d"]``,
PointRCNN's and mono3d's files have one); a projection of a flat 3-D box is not the tracker's estimate.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numba import njit
from numpy.typing import NDArray

from framework.api import Detections

KEY = "bbox2d"


def stacked_bbox2d(detections: Sequence[Detections]) -> NDArray | None:
    """``(N, 4)`` float64 image boxes of all non-empty batches in batch order (as ``stack_detections``).

    Rows of a batch without boxes are NaN; ``None`` when no batch has any (nothing to carry).
    """
    parts = [d for d in detections if len(d)]
    if len(parts) == 1:
        box = parts[0].extras.get(KEY)
        return None if box is None else np.asarray(box, np.float64).reshape(-1, 4)
    if not any(KEY in d.extras for d in parts):
        return None
    return np.concatenate([np.asarray(d.extras[KEY], np.float64).reshape(-1, 4) if KEY in d.extras
                           else np.full((len(d), 4), np.nan) for d in parts])


@njit(cache=True)
def _store(table: NDArray, track_ids: NDArray, image: NDArray, affinity: NDArray, rows: NDArray, cols: NDArray,
           threshold: float, next_id: int) -> None:
    """Matched pairs (affinity >= threshold) store their detection's box under their track's id, every other
    detection under the next new id, in detection order (AB3DMOT's births)."""
    born = np.ones(image.shape[0], np.bool_)
    for p in range(rows.shape[0]):
        if affinity[rows[p], cols[p]] >= threshold:
            born[rows[p]] = False
            table[track_ids[cols[p]]] = image[rows[p]]
    b = 0
    for d in range(image.shape[0]):
        if born[d]:
            table[next_id + b] = image[d]
            b += 1


@njit(cache=True)
def _gather(table: NDArray, numbers: NDArray, offset: int) -> NDArray:
    out = np.empty((numbers.shape[0], 4))
    for i in range(numbers.shape[0]):
        out[i] = table[numbers[i] - offset]
    return out


class BoxesById:
    """The last associated detection's image box of every track, indexed by a per-sequence track number.

    A growing ``(capacity, 4)`` table (NaN = none), written and read by one numba call per frame each (a
    frame's handful of tracks made the equivalent NumPy calls cost more than the tracker's own step).
    """

    def __init__(self) -> None:
        self._table = np.full((64, 4), np.nan)

    def reset(self) -> None:
        """Forget every box (a new sequence)."""
        self._table[:] = np.nan

    def store(self, track_ids: NDArray, image: NDArray, affinity: NDArray, rows: NDArray, cols: NDArray,
              threshold: float, next_id: int) -> None:
        """This frame's boxes: matched pairs under ``track_ids[col]``, the rest under ``next_id, next_id + 1, ...``.

        ``track_ids`` are the numbers of the tracks before the frame (all below ``next_id``).
        """
        top = next_id + len(image)
        if top > len(self._table):
            grown = np.full((max(top, 2 * len(self._table)), 4), np.nan)
            grown[:len(self._table)] = self._table
            self._table = grown
        _store(self._table, track_ids, image, affinity, rows, cols, threshold, next_id)

    def read(self, numbers: NDArray, offset: int = 0) -> NDArray:
        """``(len(numbers), 4)`` the boxes stored under ``numbers - offset`` (NaN where none)."""
        return _gather(self._table, numbers, offset)
