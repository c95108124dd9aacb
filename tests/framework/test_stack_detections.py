"""The one batch stacker (:func:`framework.tracking.common.stack_detections`) shared by trackers and the analysis."""

from __future__ import annotations

import numpy as np

from framework.tracking.common import concatenate_batches, stack_detections
from framework.types import Boxes, Detections


def _batch(n: int, p: float, sensor: str) -> Detections:
    bev = np.column_stack([np.arange(n) + 10.0, np.tile([0, 0, 2, 1], (n, 1))])
    return Detections(0, Boxes(bev), np.full(n, 2 * p), np.full(n, p), np.tile(np.eye(5), (n, 1, 1)), sensor)


def test_batches_are_stacked_in_order_and_empty_ones_skipped() -> None:
    a, empty, b = _batch(2, 0.3, "camera"), _batch(0, 0.0, "laser0"), _batch(1, 0.9, "laser1")
    stacked = stack_detections([a, empty, b])
    assert stacked.probability.tolist() == [0.3, 0.3, 0.9] and stacked.score.tolist() == [0.6, 0.6, 1.8]
    np.testing.assert_array_equal(stacked.boxes.bev[:, 0], [10, 11, 10])
    assert stacked.covariance.shape == (3, 5, 5)
    boxes, raw = concatenate_batches([a, empty, b])
    assert len(boxes) == 3 and raw.tolist() == [0.6, 0.6, 1.8]


def test_a_single_batch_is_not_copied_and_no_batch_is_empty() -> None:
    a = _batch(2, 0.3, "camera")
    stacked = stack_detections([_batch(0, 0.0, "x"), a])
    assert stacked.boxes is a.boxes and stacked.probability is a.probability and stacked.covariance is a.covariance
    none = stack_detections([])
    assert len(none.boxes) == 0 and none.covariance.shape == (0, 5, 5) and none.boxes.has_height
