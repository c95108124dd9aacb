"""Tracker ``none``: every frame's detections reported as estimates with fresh ids.

Why it exists: it is the honest no-tracking baseline. Whatever a tracker adds over raw detections
(smoothing, filling misses, suppressing one-frame false positives, keeping identities) shows up as
the difference between its curves and these. Because every detection gets an id that is never
seen again, every frame-to-frame continuation counts against it, which is exactly what "no
tracking" means for identity metrics.

The 1-second prediction and the scores use the numba helpers of :mod:`plugins.trackers.ego_boxes`
(bit-identical to :func:`framework.tracking.common.future_motion`, ``move_boxes`` and ``positive_score``,
and faster: a frame is two numba calls).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from framework.api import (
    Boxes,
    Detections,
    FrameInputs,
    SequenceInfo,
    Tracker,
    TrackerSpec,
    TrackEstimates,
    concatenate_batches,
    hookimpl,
)
from plugins.trackers.ego_boxes import compose_motion, motion_yaw, moved_and_scored, positive_scores
from plugins.trackers.image_boxes import stacked_bbox2d


@dataclass
class NoTrackingParams:
    """Config keys of tracker ``none``: none. Its prediction horizon is the evaluation's (``FrameInputs.horizon``)."""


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
        if len(detections) == 1 and len(detections[0]):   # what stacking one batch gives, without the call
            boxes, raw = detections[0].boxes, detections[0].score
        else:
            boxes, raw = concatenate_batches(detections)
        n = len(raw)
        bbox2d = stacked_bbox2d(detections)      # each estimate is its detection: its image box too
        ids = np.arange(self._next_id + 1, self._next_id + n + 1, dtype=np.int64)
        self._next_id += n
        horizon = inputs.horizon
        known, motion = compose_motion(np.asarray(inputs.future_ego, dtype=np.float64), horizon)
        # The detections were checked when read, the rest is made here: no second check (the runner's).
        if not known:
            return TrackEstimates.trusted(inputs.frame, ids, boxes, positive_scores(raw), bbox2d=bbox2d)
        z = np.zeros(n) if boxes.z is None else boxes.z
        bev, moved_z, score = moved_and_scored(boxes.bev, z, raw, motion, motion_yaw(motion))
        moved = Boxes.trusted(bev, moved_z, boxes.half_height) if boxes.has_height else Boxes.trusted(bev)
        return TrackEstimates.trusted(inputs.frame, ids, boxes, score, {horizon: moved}, bbox2d)


@hookimpl
def persistbench_trackers() -> list[TrackerSpec]:
    """The ``none`` tracker."""
    return [TrackerSpec(
        name="none",
        factory=NoTracking,
        params=NoTrackingParams,
        summary="each frame's detections reported as estimates with fresh ids — the honest no-tracking baseline",
    )]
