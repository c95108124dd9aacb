"""Small pieces shared by tracker plugins: score transform, ego-motion helpers, batch stacking.

They live here rather than in one tracker so that every tracker reports scores and places its
1-second predictions the same way (the evaluation compares trackers on exactly these).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.special import expit

from framework.types import Boxes, Detections, wrap_angle


def positive_score(raw: NDArray) -> NDArray:
    """Map raw detector scores to (0, 1] with the logistic function.

    The evaluator's matcher needs strictly positive scores (its cost is ``-score``), while raw
    detector scores (PointRCNN: about -0.85 to 15.6) can be negative. The logistic function is
    strictly monotone, so every threshold sweep over it gives the same curves as a sweep over the
    raw score. It saturates to 1.0 in float64 above a raw score of about 37 and is clipped at the
    smallest positive float below about -745; neither occurs with real detector scores.
    """
    return np.maximum(expit(np.asarray(raw, dtype=np.float64)), np.finfo(np.float64).tiny)


def future_motion(future_ego: NDArray, horizon: int) -> NDArray | None:
    """``(4, 4)`` BEV motion from the current frame into frame ``current + horizon``.

    Composes ``future_ego[horizon - 1] @ ... @ future_ego[0]`` (element ``h - 1`` maps frame
    ``k + h - 1`` into ``k + h``, :class:`framework.types.FrameInputs`). Returns ``None`` when the
    sequence ends before the horizon, so that no prediction is reported there.
    """
    if horizon <= 0 or len(future_ego) < horizon:
        return None
    motion = np.eye(4)
    for step in np.asarray(future_ego, dtype=np.float64)[:horizon]:
        motion = step @ motion
    return motion


def move_boxes(boxes: Boxes, motion: NDArray) -> Boxes:
    """Express ``boxes`` in another BEV frame: centres moved by ``motion``, headings turned by its yaw.

    Boxes without heights use the planar part of the transform (their centre taken at z = 0),
    which is exact for the flat ego motion of KITTI to well under a centimetre.
    """
    bev = boxes.bev.copy()
    yaw = np.arctan2(motion[1, 0], motion[0, 0])
    z = np.zeros(len(bev)) if boxes.z is None else boxes.z
    points = np.column_stack([bev[:, 0], bev[:, 1], z, np.ones(len(bev))]) @ motion.T
    bev[:, 0:2] = points[:, 0:2]
    bev[:, 2] = wrap_angle(bev[:, 2] + yaw)
    if boxes.has_height:
        return Boxes(bev, points[:, 2], boxes.half_height)
    return Boxes(bev)


class StackedDetections(NamedTuple):
    """The detections of all batches of one frame, one row each: boxes, raw scores, probabilities, noise."""

    boxes: Boxes
    score: NDArray
    probability: NDArray
    covariance: NDArray


def stack_detections(detections: Sequence[Detections]) -> StackedDetections:
    """All batches of one frame stacked, in batch order; empty batches are skipped.

    The one stacker of the project (trackers and the persistence analysis use it), so a multi-sensor
    frame is merged the same way everywhere. A frame with a single non-empty batch copies nothing.
    """
    parts = [d for d in detections if len(d)]
    if len(parts) == 1:
        d = parts[0]
        return StackedDetections(d.boxes, d.score, d.probability, d.covariance)
    if not parts:
        return StackedDetections(Boxes.empty(with_height=True), np.zeros(0), np.zeros(0), np.zeros((0, 5, 5)))
    return StackedDetections(Boxes.concatenate([d.boxes for d in parts]), np.concatenate([d.score for d in parts]),
                             np.concatenate([d.probability for d in parts]),
                             np.concatenate([d.covariance for d in parts]))


def concatenate_batches(detections: Sequence[Detections]) -> tuple[Boxes, NDArray]:
    """All batches of one frame stacked: (boxes, raw scores) of :func:`stack_detections`."""
    stacked = stack_detections(detections)
    return stacked.boxes, stacked.score
