"""Tracker ``nearest``: nearest-neighbour association with a constant-velocity (alpha-beta) filter.

An example of a third-party tracker (docs/writing_plugins.md walks through it). It is deliberately
simple, so that every convention of the plugin API is visible in a few lines:

* boxes are in the bird's-eye-view (BEV) frame of the current frame (x forward, y left, metres) with
  *half* lengths and widths; the tracks are moved into the new frame with ``inputs.ego_from_previous``
  before they are predicted, so the velocity is the object's own motion, not the ego car's;
* scores are in (0, 1] (the logistic function of the detector's raw score), ids are unique per frame;
* the 1-second prediction goes in ``predicted={inputs.horizon: Boxes}``, placed with the true future ego
  motion ``inputs.future_ego`` (:func:`future_motion`), and only when the run asks for one.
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
    future_motion,
    hookimpl,
    move_boxes,
    param,
    positive_score,
)


@dataclass
class NearestParams:
    """Config keys ``tracker.*`` of ``nearest`` (``python run.py tracker=nearest tracker.gate=3``)."""

    gate: float = param(2.0, gt=0, le=20)  #: largest centre distance [m] between a prediction and its detection
    alpha: float = param(0.7, gt=0, le=1)  #: weight of the detection in the new position (1 = jump to it)
    beta: float = param(0.3, ge=0, le=1)  #: weight of the innovation in the new velocity
    max_misses: int = param(2, ge=0, le=100)  #: frames a track is kept (and reported) without a detection
    miss_decay: float = param(0.5, gt=0, le=1)  #: score factor per missed frame, so coasting tracks rank lower


class Nearest(Tracker):
    """Tracks as rows of NumPy arrays: position and velocity (per frame) in the current BEV frame."""

    def __init__(self, params: NearestParams) -> None:
        self.params = params
        self.start_sequence(None)

    def start_sequence(self, info: SequenceInfo | None) -> None:
        """Forget every track; ids restart at 1 (the contract checks that a restart repeats a run)."""
        self._boxes = Boxes.empty(with_height=True)  # last estimate of each track
        self._velocity = np.zeros((0, 2))  # metres per frame, BEV axes of the current frame
        self._score = np.zeros(0)
        self._misses = np.zeros(0, np.int64)
        self._ids = np.zeros(0, np.int64)
        self._next_id = 1

    def step(self, inputs: FrameInputs, detections: Sequence[Detections]) -> TrackEstimates:
        """Ego motion, predict, associate, update, start new tracks, drop old ones, report."""
        p = self.params
        # 1. Move the tracks into this frame's BEV frame (the ego car moved), then predict.
        predicted = move_boxes(self._boxes, inputs.ego_from_previous)
        velocity = self._velocity @ inputs.ego_from_previous[:2, :2].T  # a vector turns, it does not shift
        bev = predicted.bev.copy()
        bev[:, :2] += velocity
        # 2. Associate greedily, closest pair first, within the gate.
        boxes, raw = concatenate_batches(detections)  # every sensor batch of this frame, one row each
        distance = np.linalg.norm(bev[:, None, :2] - boxes.bev[None, :, :2], axis=2)
        track_of = np.full(len(raw), -1)
        for flat in np.argsort(distance, axis=None, kind="stable"):
            t, d = np.unravel_index(flat, distance.shape)
            if distance[t, d] > p.gate:
                break
            if track_of[d] < 0 and t not in track_of:
                track_of[d] = t
        matched = np.flatnonzero(track_of >= 0)
        rows = track_of[matched]
        # 3. Update the matched tracks: alpha-beta filter on the centre, the rest from the detection.
        innovation = boxes.bev[matched, :2] - bev[rows, :2]
        bev[rows, :2] += p.alpha * innovation
        velocity[rows] += p.beta * innovation
        bev[rows, 2:] = boxes.bev[matched, 2:]  # heading and half sizes
        z, half_height = _heights(predicted, len(bev))
        z[rows], half_height[rows] = _heights(boxes.take(matched), len(matched))
        score = self._score * p.miss_decay
        score[rows] = positive_score(raw[matched])
        misses = self._misses + 1
        misses[rows] = 0
        # 4. Unmatched detections start tracks; tracks missed too often end.
        new = np.flatnonzero(track_of < 0)
        new_z, new_half_height = _heights(boxes.take(new), len(new))
        keep = misses <= p.max_misses
        self._boxes = Boxes(np.concatenate([bev[keep], boxes.bev[new]]),
                            np.concatenate([z[keep], new_z]), np.concatenate([half_height[keep], new_half_height]))
        self._velocity = np.concatenate([velocity[keep], np.zeros((len(new), 2))])
        self._score = np.concatenate([score[keep], positive_score(raw[new])])
        self._misses = np.concatenate([misses[keep], np.zeros(len(new), np.int64)])
        self._ids = np.concatenate([self._ids[keep], np.arange(self._next_id, self._next_id + len(new))])
        self._next_id += len(new)
        return TrackEstimates(inputs.frame, self._ids, self._boxes, self._score, self._prediction(inputs))

    def _prediction(self, inputs: FrameInputs) -> dict[int, Boxes]:
        """Each track ``inputs.horizon`` frames ahead at constant velocity, in that future frame's BEV frame."""
        motion = future_motion(inputs.future_ego, inputs.horizon)
        if motion is None:  # no prediction asked for (horizon 0), or the sequence ends before it
            return {}
        ahead = self._boxes.bev.copy()
        ahead[:, :2] += inputs.horizon * self._velocity
        return {inputs.horizon: move_boxes(Boxes(ahead, self._boxes.z, self._boxes.half_height), motion)}


def _heights(boxes: Boxes, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Centre height and half height of ``n`` boxes; a BEV-only detector gives none, so use a car's."""
    if boxes.has_height:
        return np.array(boxes.z), np.array(boxes.half_height)
    return np.full(n, -0.8), np.full(n, 0.8)  # camera 1.65 m above the road, cars 1.6 m high


@hookimpl
def persistbench_trackers() -> list[TrackerSpec]:
    """The ``nearest`` tracker (``tracker=nearest``)."""
    return [TrackerSpec(name="nearest", factory=Nearest, params=NearestParams,
                        summary="example plugin: nearest-neighbour association, constant-velocity prediction")]
