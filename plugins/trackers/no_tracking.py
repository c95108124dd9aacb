"""Tracker ``none``: every frame's detections reported as estimates with fresh ids.

Why it exists: it is the honest no-tracking baseline. Whatever a tracker adds over raw detections
(smoothing, filling misses, suppressing one-frame false positives, keeping identities) shows up as
the difference between its curves and these. Because every detection gets an id that is never
seen again, every frame-to-frame continuation counts against it, which is exactly what "no
tracking" means for identity metrics.

The 1-second prediction uses the numba ego-motion helpers of :mod:`plugins.trackers.ego_boxes`
(bit-identical to :func:`framework.tracking.common.future_motion` and ``move_boxes``, and faster).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from framework.api import (
    Detections,
    FrameInputs,
    SequenceInfo,
    Tracker,
    TrackerSpec,
    TrackEstimates,
    concatenate_batches,
    hookimpl,
    positive_score,
)
from plugins.trackers.ego_boxes import compose_motion, moved_boxes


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
        boxes, raw = concatenate_batches(detections)
        n = len(boxes)
        ids = np.arange(self._next_id, self._next_id + n, dtype=np.int64) + 1
        self._next_id += n
        predicted = {}
        known, motion = compose_motion(np.asarray(inputs.future_ego, dtype=np.float64), inputs.horizon)
        if known:
            predicted[inputs.horizon] = moved_boxes(boxes.bev, boxes.z, boxes.half_height, motion)
        # The detections were checked when read, the rest is made here: no second check (the runner's).
        return TrackEstimates.trusted(inputs.frame, ids, boxes, positive_score(raw), predicted)


@hookimpl
def persistbench_trackers() -> list[TrackerSpec]:
    """The ``none`` tracker."""
    return [TrackerSpec(
        name="none",
        factory=NoTracking,
        params=NoTrackingParams,
        summary="each frame's detections reported as estimates with fresh ids — the honest no-tracking baseline",
    )]
