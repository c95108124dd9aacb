"""What every built-in tracker reports beside its BEV state (issue 18): heights and the detections' image boxes.

AB3DMOT reports its own z and h and the last matched detection's 2-D box; ``none`` its detection's;
PDFMHT carries both from its associated detections (:mod:`plugins.trackers.pdfmht.heights`).
"""

from __future__ import annotations

import numpy as np
import pytest

from framework.errors import PluginError, RecordError
from framework.plugin_checks import checked_estimates
from framework.types import Boxes, Detections, FrameInputs, TrackEstimates
from plugins.trackers import ab3dmot, no_tracking
from plugins.trackers.pdfmht import heights
from plugins.trackers.pdfmht.plugin import persistbench_trackers as pdfmht_trackers

NOISE = np.diag(np.square([0.4, 0.4, 0.2, 0.5, 0.25]))


def inputs(k: int) -> FrameInputs:
    return FrameInputs(k, np.eye(4), np.tile(np.eye(4), (10, 1, 1)), horizon=10)


def batch(k: int, xs: list[float], z: list[float], box_left: list[float], with_boxes: bool = True) -> Detections:
    """Cars at (x, 0) with centre heights ``z`` and image boxes starting at ``box_left`` px."""
    n = len(xs)
    bev = np.array([[x, 4.0 * i, 0.0, 2.0, 0.8] for i, x in enumerate(xs)]).reshape(n, 5)
    boxes = Boxes(bev, np.array(z, float), np.full(n, 0.75))
    extras = {"bbox2d": np.array([[b, 150.0, b + 40.0, 190.0] for b in box_left]).reshape(n, 4)} if with_boxes else {}
    return Detections(k, boxes, np.full(n, 5.0), np.full(n, 0.9), np.tile(NOISE, (n, 1, 1)), "pointrcnn", extras)


@pytest.mark.parametrize("module", [ab3dmot, no_tracking])
def test_ab3dmot_and_none_report_the_matched_detections_image_box(module: object) -> None:
    tracker = module.persistbench_trackers()[0].build({})
    tracker.start_sequence(None)
    for k in range(4):
        est = tracker.step(inputs(k), [batch(k, [20.0 + 0.1 * k], [-0.8], [500.0 + k])])
        assert est.bbox2d is not None and est.bbox2d.shape == (1, 4)
        assert est.bbox2d[0, 0] == 500.0 + k           # this frame's detection's box
        assert est.boxes.has_height and abs(est.boxes.z[0] + 0.8) < 1e-9
        assert est.predicted[10].has_height
        checked_estimates(est, k, 10, module.__name__)
    est = tracker.step(inputs(4), [batch(4, [], [], [])])
    if module is ab3dmot:  # a track missed this frame is reported with its last matched detection's box
        assert est.bbox2d is not None and est.bbox2d[0, 0] == 503.0
    without = tracker.step(inputs(5), [batch(5, [21.0], [-0.8], [0.0], with_boxes=False)])
    assert module is ab3dmot or without.bbox2d is None


def test_pdfmht_carries_and_filters_heights_and_keeps_the_latest_box() -> None:
    tracker = pdfmht_trackers()[0].build({})
    tracker.start_sequence(None)
    zs = [-0.8, -0.6, -0.7, -0.7]
    for k, z in enumerate(zs):
        est = tracker.step(inputs(k), [batch(k, [20.0], [z], [500.0 + k])])
    assert len(est) == 1 and est.boxes.has_height and est.predicted[10].has_height
    expected = zs[0]
    for z in zs[1:]:
        expected += heights.GAIN * (z - expected)
    assert est.boxes.z[0] == pytest.approx(expected) and est.boxes.half_height[0] == pytest.approx(0.75)
    assert est.predicted[10].z[0] == est.boxes.z[0]
    assert est.bbox2d[0, 0] == 503.0
    missed = tracker.step(inputs(4), [batch(4, [], [], [])])
    assert len(missed) == 1 and missed.bbox2d[0, 0] == 503.0 and missed.boxes.z[0] == est.boxes.z[0]
    checked_estimates(missed, 4, 10, "pdfmht")


def test_pdfmht_without_heights_reports_bev_only() -> None:
    tracker = pdfmht_trackers()[0].build({"hypotheses": 3})
    tracker.start_sequence(None)
    for k in range(3):
        bev = np.array([[20.0, 0.0, 0.0, 2.0, 0.8]])
        est = tracker.step(inputs(k), [Detections(k, Boxes(bev), np.zeros(1), np.full(1, 0.9), NOISE[None], "x")])
    assert len(est) and not est.boxes.has_height and est.bbox2d is None


def test_observe_kernel_births_filters_and_keeps_on_missing_values() -> None:
    outline = np.full((3, 6), np.nan)
    measured = np.array([[-1.0, 0.7, 1, 2, 3, 4], [np.nan, np.nan, np.nan, np.nan, np.nan, np.nan]])
    heights.observe(outline, np.array([2]), measured, np.array([0]), born=True)
    assert outline[2].tolist() == [-1.0, 0.7, 1, 2, 3, 4] and np.isnan(outline[:2]).all()
    heights.observe(outline, np.array([2]), np.array([[-2.0, 0.9, 5, 6, 7, 8]]), np.array([0]))
    assert outline[2].tolist() == pytest.approx([-1.5, 0.8, 5, 6, 7, 8])
    heights.observe(outline, np.array([2]), measured, np.array([1]))  # a detection without: kept
    assert outline[2].tolist() == pytest.approx([-1.5, 0.8, 5, 6, 7, 8])
    z, hh, box = heights.reported_outline(outline, np.array([0, 2]))
    assert z is None and hh is None and np.isnan(box[0]).all() and box[1].tolist() == [5, 6, 7, 8]


def test_estimates_bbox2d_is_checked_at_the_plugin_boundary() -> None:
    boxes = Boxes(np.array([[10.0, 0, 0, 2, 1], [20.0, 0, 0, 2, 1]]))
    ok = TrackEstimates(0, np.array([1, 2]), boxes, np.array([0.5, 0.5]),
                        bbox2d=np.array([[1.0, 2, 3, 4], [np.nan] * 4]))
    assert ok.bbox2d.shape == (2, 4)
    for bad, message in ((np.zeros((1, 4)), "shape"), (np.array([[1.0, 2, 3, np.nan], [1, 2, 3, 4]]), "4 NaN"),
                         (np.array([[3.0, 2, 1, 4], [1, 2, 3, 4]]), "x1 <= x2"),
                         (np.array([[1, 2, 3, 4], [1, 2, 3, 4]]), "float64")):
        est = TrackEstimates.trusted(0, np.array([1, 2]), boxes, np.array([0.5, 0.5]), bbox2d=bad)
        with pytest.raises(PluginError, match=message):
            checked_estimates(est, 0, 0, "mine")
        if message != "float64":  # the constructor converts to float64
            with pytest.raises(RecordError, match=message):
                TrackEstimates(0, np.array([1, 2]), boxes, np.array([0.5, 0.5]), bbox2d=bad)
