"""Boxes moved into a future ego frame, built without the record checks (trackers ``ab3dmot``, ``none``).

Why not :func:`framework.tracking.common.move_boxes`: that builds checked :class:`Boxes`, which copies
and validates every column; in a tracker's per-frame path the arrays are ones it has just made, so
:meth:`Boxes.trusted` wraps them instead (the runner checks every record at the plugin boundary).
The arithmetic is the same, operation for operation, so the boxes are bit-identical.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from framework.api import Boxes, wrap_angle


def moved_boxes(bev: NDArray, z: NDArray | None, half_height: NDArray | None, motion: NDArray) -> Boxes:
    """Boxes ``(bev, z, half_height)`` expressed in the frame ``motion`` maps into (see ``move_boxes``).

    Centres are moved by the ``(4, 4)`` motion, headings turned by its yaw; boxes without heights use
    the planar part (centre taken at z = 0) and stay BEV-only. The inputs are not modified.
    """
    out = bev.copy()
    yaw = np.arctan2(motion[1, 0], motion[0, 0])
    n = len(bev)
    points = np.column_stack([bev[:, 0], bev[:, 1], np.zeros(n) if z is None else z, np.ones(n)]) @ motion.T
    out[:, 0:2] = points[:, 0:2]
    out[:, 2] = wrap_angle(out[:, 2] + yaw)
    if z is not None and half_height is not None:
        return Boxes.trusted(out, points[:, 2].copy(), half_height)
    return Boxes.trusted(out)
