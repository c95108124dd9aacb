"""The detections' 2-D image boxes, stacked as the trackers stack the detections, and kept per track.

Why: the KITTI text output carries a 2-D box per row (issue 18), and the standard KITTI 2-D evaluation
scores it. The box a tracker can vouch for is its associated detection's (``Detections.extras["bbox2d"]``,
PointRCNN's and mono3d's files have one); a projection of a flat 3-D box is not the tracker's estimate.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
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


class BoxesById:
    """The last associated detection's image box of every track, indexed by a per-sequence track number.

    A growing ``(capacity, 4)`` table (NaN = none): one fancy-indexed write per frame for the matched and
    new tracks and one read for the reported ones, so no per-object Python loop.
    """

    def __init__(self) -> None:
        self._table = np.full((64, 4), np.nan)

    def reset(self) -> None:
        """Forget every box (a new sequence)."""
        self._table[:] = np.nan

    def write(self, numbers: NDArray, boxes: NDArray) -> None:
        """Store ``boxes`` (rows) under track ``numbers`` (non-negative ints)."""
        if len(numbers) == 0:
            return
        top = int(numbers.max()) + 1
        if top > len(self._table):
            grown = np.full((max(top, 2 * len(self._table)), 4), np.nan)
            grown[:len(self._table)] = self._table
            self._table = grown
        self._table[numbers] = boxes

    def read(self, numbers: NDArray) -> NDArray:
        """``(len(numbers), 4)`` the stored boxes (NaN where none)."""
        out = np.full((len(numbers), 4), np.nan)
        inside = numbers < len(self._table)
        out[inside] = self._table[numbers[inside]]
        return out
