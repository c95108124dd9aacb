"""The outputs of the simple trackers (``ab3dmot``, ``none``) in numba: boxes moved into a future ego frame, scores.

Why not :func:`framework.tracking.common.future_motion`, ``move_boxes`` and ``positive_score``: those
build a checked :class:`Boxes` and make many tiny NumPy calls, most of a simple tracker's time per
frame. These do the same operations in the same order (the products by the same BLAS routines as
NumPy's ``matmul``, :func:`times_transpose`; the logistic function as SciPy's ``expit`` computes it),
so the results are bit-identical; the boxes are wrapped by :meth:`Boxes.trusted`, since the runner
checks every record at the plugin boundary anyway. tests/trackers/test_ab3dmot_kernels.py pins them
against the NumPy helpers, bit for bit.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numpy.typing import NDArray

from framework.api import Boxes

_PI = np.pi
_TWO_PI = 2 * np.pi
_TINY = float(np.finfo(np.float64).tiny)


@nb.njit(cache=True)
def times_transpose(rows: NDArray, matrix: NDArray) -> NDArray:
    """``rows @ matrix.T`` rounded as NumPy's ``matmul`` rounds it: BLAS ``gemv`` for one row, ``gemm`` else.

    NumPy treats a ``(1, k)`` left operand as a vector (``gemv``), which can round differently from
    the ``gemm`` that numba's ``@`` calls for any 2-D operands.
    """
    m = np.ascontiguousarray(matrix)
    if rows.shape[0] == 1:
        out = np.empty((1, m.shape[0]))
        out[0] = np.dot(m, np.ascontiguousarray(rows[0]))
        return out
    return np.ascontiguousarray(rows) @ np.ascontiguousarray(m.T)


@nb.njit(cache=True)
def compose_motion(future_ego: NDArray, horizon: int) -> tuple[bool, NDArray]:
    """``(known, motion)``: ``future_ego[horizon - 1] @ ... @ future_ego[0]``, or ``known`` False near the end."""
    motion = np.eye(4)
    if horizon <= 0 or future_ego.shape[0] < horizon:
        return False, motion
    for h in range(horizon):
        motion = np.ascontiguousarray(future_ego[h]) @ motion
    return True, motion


@nb.njit(cache=True)
def move_columns(bev: NDArray, z: NDArray, motion: NDArray, yaw: float) -> NDArray:
    """In place: ``bev``'s centres and headings in the frame ``motion`` maps into; returns the new heights.

    ``z`` is the box-centre height (zeros for BEV-only boxes); ``yaw`` is ``arctan2(m10, m00)``.
    """
    n = bev.shape[0]
    points = np.empty((n, 4))
    for k in range(n):
        points[k, 0] = bev[k, 0]
        points[k, 1] = bev[k, 1]
        points[k, 2] = z[k]
        points[k, 3] = 1.0
    points = times_transpose(points, motion)
    out_z = np.empty(n)
    for k in range(n):
        bev[k, 0] = points[k, 0]
        bev[k, 1] = points[k, 1]
        bev[k, 2] = (bev[k, 2] + yaw + _PI) % _TWO_PI - _PI
        out_z[k] = points[k, 2]
    return out_z


@nb.njit(cache=True)
def positive_scores(raw: NDArray) -> NDArray:
    """:func:`framework.tracking.common.positive_score`: ``max(1 / (1 + exp(-raw)), tiny)`` (SciPy's expit)."""
    out = np.empty(raw.shape[0])
    for k in range(raw.shape[0]):
        value = 1.0 / (1.0 + math.exp(-raw[k]))
        out[k] = _TINY if value < _TINY else value
    return out


@nb.njit(cache=True)
def moved_and_scored(bev: NDArray, z: NDArray, raw: NDArray, motion: NDArray,
                     yaw: float) -> tuple[NDArray, NDArray, NDArray]:
    """``(bev, z)`` of boxes moved by ``motion`` (:func:`move_columns`, on a copy); :func:`positive_scores`."""
    out = bev.copy()
    return out, move_columns(out, z, motion, yaw), positive_scores(raw)


def motion_yaw(motion: NDArray) -> float:
    """The heading turn of a BEV motion, as ``move_boxes`` computes it."""
    return float(np.arctan2(motion[1, 0], motion[0, 0]))


def moved_boxes(bev: NDArray, z: NDArray | None, half_height: NDArray | None, motion: NDArray) -> Boxes:
    """Boxes ``(bev, z, half_height)`` expressed in the frame ``motion`` maps into (see ``move_boxes``).

    Boxes without heights use the planar part (centre taken at z = 0) and stay BEV-only. The inputs
    are not modified.
    """
    out = bev.copy()
    moved_z = move_columns(out, np.zeros(len(bev)) if z is None else z, motion, motion_yaw(motion))
    if z is not None and half_height is not None:
        return Boxes.trusted(out, moved_z, half_height)
    return Boxes.trusted(out)
