"""The one-pass sequence matcher gives the frame-by-frame records of ``match_frame``, bit for bit.

``match_sequence`` runs the DontCare test, the IoU and the forced assignments of a whole sequence in one
numba kernel and sends only frames with a real choice to SciPy's solver. The reference here is the
frame-by-frame path it replaced: ``keep_estimates`` then ``match_frame`` (which always calls the solver).
Real detections of real scenes exercise DontCare regions, ignored vans and empty frames; crowded synthetic
frames force conflicts, ties and zero scores.
"""

from __future__ import annotations

import numpy as np
import pytest

from framework.estimates import EstimateTable
from framework.evaluation.prepare import (
    EvalParams,
    empty_ground_truth,
    keep_estimates,
    match_frame,
    match_sequence,
)
from framework.ground_truth import DONTCARE
from framework.kitti.calib import read_calibration
from framework.kitti.detections import read_detections
from framework.kitti.labels import read_tracking_labels
from framework.kitti.layout import KittiTrackingRoot, default_root
from framework.types import Boxes

FIELDS = ("frame", "est_track_id", "est_score", "est_gt_row", "est_iou", "est_is_tp", "est_is_ignored",
          "gt_track_id", "iou_scored")


def reference(labels, table, frames, calibration, params, iou_threshold):
    """The frame-by-frame matching (every frame through the solver)."""
    out = []
    for frame in frames:
        rows = np.flatnonzero(table.frame == frame)
        gt = labels.get(int(frame)) or empty_ground_truth(int(frame))
        boxes = Boxes(table.boxes.bev[rows])
        keep = keep_estimates(boxes, gt.bbox2d[gt.category == DONTCARE], calibration, params)
        out.append(match_frame(gt, boxes, table.track_id[rows], table.score[rows], calibration, params,
                               iou_threshold, keep))
    return out


def assert_same(got, want):
    assert len(got) == len(want)
    for g, w in zip(got, want, strict=True):
        for name in FIELDS:
            a, b = getattr(g, name), getattr(w, name)
            if name == "frame":
                assert a == b
                continue
            assert a.dtype == b.dtype and a.shape == b.shape, (name, g.frame, a.dtype, b.dtype, a.shape, b.shape)
            assert np.array_equal(a, b), (name, g.frame)


def detections_table(sequence: int, jitter: float = 0.0, seed: int = 0) -> EstimateTable:
    raw = read_detections(default_root() / "detections" / "pointrcnn", sequence)
    frames, bev, score = [], [], []
    for frame, det in sorted(raw.items()):
        frames.append(np.full(len(det.score), frame, np.int64))
        bev.append(det.boxes.bev)
        score.append(1.0 / (1.0 + np.exp(-(det.score - 3.0))))
    bev = np.concatenate(bev)
    rng = np.random.default_rng(seed)
    if jitter:
        bev = bev + rng.normal(0, jitter, bev.shape) * [1, 1, 0.1, 0, 0]
    frame = np.concatenate(frames)
    return EstimateTable(frame, np.arange(len(frame), dtype=np.int64), Boxes(bev), np.concatenate(score))


@pytest.mark.parametrize("sequence", [0, 1, 5])
@pytest.mark.parametrize("iou_threshold", [0.1, 0.3, 0.7])
def test_real_detections_match_frame_by_frame(sequence, iou_threshold):
    root = KittiTrackingRoot(default_root())
    labels = read_tracking_labels(root.label_path(sequence))
    calibration = read_calibration(root.calib_path(sequence))
    table = detections_table(sequence)
    frames = np.arange(0, max(labels) + 3)  # the last frames have no labels
    params = EvalParams()
    assert_same(match_sequence(labels, table, frames, calibration, params, iou_threshold),
                reference(labels, table, frames, calibration, params, iou_threshold))


def test_crowded_frames_with_ties_and_zero_scores_match_frame_by_frame():
    """Each GT gets several near-copies (conflicts), some with equal scores (ties), some scoring 0."""
    root = KittiTrackingRoot(default_root())
    labels = read_tracking_labels(root.label_path(1))
    calibration = read_calibration(root.calib_path(1))
    rng = np.random.default_rng(3)
    frames, bev, score = [], [], []
    for frame in range(0, 100):
        gt = labels[frame]
        real = np.flatnonzero(gt.category != DONTCARE)
        for _copy in range(3):
            b = gt.boxes.bev[real] + rng.normal(0, 0.3, (len(real), 5)) * [1, 1, 0.1, 0, 0]
            frames.append(np.full(len(real), frame, np.int64))
            bev.append(b)
            score.append(np.where(rng.random(len(real)) < 0.3, 0.5, rng.choice([0.0, 0.2, 0.9], len(real))))
    frame = np.concatenate(frames)
    table = EstimateTable(frame, np.arange(len(frame), dtype=np.int64), Boxes(np.concatenate(bev)),
                          np.concatenate(score))
    params = EvalParams()
    frames_wanted = np.arange(0, 100)
    got = match_sequence(labels, table, frames_wanted, calibration, params, 0.3)
    assert_same(got, reference(labels, table, frames_wanted, calibration, params, 0.3))
    assert sum(int(m.est_is_tp.sum()) for m in got) > 0


def test_frames_subset_and_unsorted_table():
    """Prediction matching passes a later start frame; a table need not be sorted by frame."""
    root = KittiTrackingRoot(default_root())
    labels = read_tracking_labels(root.label_path(1))
    calibration = read_calibration(root.calib_path(1))
    table = detections_table(1, jitter=0.2, seed=5)
    order = np.random.default_rng(1).permutation(len(table))
    shuffled = EstimateTable(table.frame[order], table.track_id[order], Boxes(table.boxes.bev[order]),
                             table.score[order])
    frames = np.arange(10, 200)
    params = EvalParams()
    assert_same(match_sequence(labels, shuffled, frames, calibration, params, 0.1),
                reference(labels, shuffled, frames, calibration, params, 0.1))


def test_empty_table_and_missing_labels():
    calibration = read_calibration(KittiTrackingRoot(default_root()).calib_path(0))
    empty = EstimateTable(np.zeros(0, np.int64), np.zeros(0, np.int64), Boxes.empty(), np.zeros(0))
    frames = np.arange(5)
    params = EvalParams()
    assert_same(match_sequence({}, empty, frames, calibration, params, 0.3),
                reference({}, empty, frames, calibration, params, 0.3))
