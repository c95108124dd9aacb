"""Tracker ``none``: every frame's detections reported as estimates with fresh ids.

Why it exists: it is the honest no-tracking baseline. Whatever a tracker adds over raw detections
(smoothing, filling misses, suppressing one-frame false positives, keeping identities) shows up as
the difference between its curves and these. Because every detection gets an id that is never
seen again, every frame-to-frame continuation counts against it, which is exactly what "no
tracking" means for identity metrics.

The module also holds the two small ego-motion helpers that both built-in trackers use to place
1-second predictions in a future frame (:func:`future_motion`, :func:`move_boxes`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.special import expit

from framework.errors import ConfigError
from framework.hookspecs import hookimpl
from framework.interfaces import Tracker
from framework.plugins import TrackerSpec
from framework.types import Boxes, Detections, FrameInputs, SequenceInfo, TrackEstimates, wrap_angle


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


def concatenate_batches(detections: Sequence[Detections]) -> tuple[Boxes, NDArray]:
    """All batches of one frame stacked: (boxes, raw scores). Empty batches are skipped."""
    parts = [d for d in detections if len(d)]
    if not parts:
        return Boxes.empty(with_height=True), np.zeros(0)
    if len(parts) == 1:
        return parts[0].boxes, parts[0].score
    return Boxes.concatenate([d.boxes for d in parts]), np.concatenate([d.score for d in parts])


@dataclass
class NoTrackingParams:
    """Config keys of tracker ``none``.

    Attributes
    ----------
    predict_frames
        Horizon [frames] of the reported prediction (10 = 1 s at KITTI's 10 Hz); 0 disables it.
    """

    predict_frames: int = 10

    def __post_init__(self) -> None:
        if int(self.predict_frames) != self.predict_frames or self.predict_frames < 0:
            raise ConfigError(f"none: predict_frames must be a non-negative integer; got {self.predict_frames!r}")
        self.predict_frames = int(self.predict_frames)


class NoTracking(Tracker):
    """Reports each detection once, under an id never used before in the sequence.

    Score: the logistic function of the raw detector score (:func:`positive_score`).

    Prediction: the detection box itself moved by the *true* future ego motion, i.e. the
    assumption that the world is static. It is the prediction a system without any motion model
    can make, and it is exact for parked cars, which dominate KITTI.
    """

    def __init__(self, params: NoTrackingParams) -> None:
        self.params = params
        self._next_id = 0

    def start_sequence(self, info: SequenceInfo | None) -> None:
        """Restart ids at 1."""
        self._next_id = 0

    def step(self, inputs: FrameInputs, detections: Sequence[Detections]) -> TrackEstimates:
        """Report this frame's detections under fresh ids."""
        boxes, raw = concatenate_batches(detections)
        n = len(boxes)
        ids = np.arange(self._next_id, self._next_id + n, dtype=np.int64) + 1
        self._next_id += n
        predicted = {}
        motion = future_motion(inputs.future_ego, self.params.predict_frames)
        if motion is not None:
            predicted[self.params.predict_frames] = move_boxes(boxes, motion)
        return TrackEstimates(inputs.frame, ids, boxes, positive_score(raw), predicted)


@hookimpl
def persistbench_trackers() -> list[TrackerSpec]:
    """The ``none`` tracker."""
    return [TrackerSpec(
        name="none",
        factory=NoTracking,
        params=NoTrackingParams,
        summary="each frame's detections reported as estimates with fresh ids — the honest no-tracking baseline",
    )]
