"""Behaviour of the PDFMHT tracker loop on small synthetic scenes."""

from __future__ import annotations

import numpy as np
import pytest

from framework.errors import ConfigError
from framework.types import Boxes, Detections, FrameInputs
from plugins.trackers.pdfmht.params import PDFMHTParams
from plugins.trackers.pdfmht.plugin import persistbench_trackers
from plugins.trackers.pdfmht.tracker import PDFMHT

NOISE = np.diag(np.square([0.4, 0.4, 0.2, 0.5, 0.25]))


def ego(dx: float = 0.0, yaw: float = 0.0) -> np.ndarray:
    """BEV motion of the world into the ego frame when the ego car drives dx forward and turns yaw."""
    c, s = np.cos(yaw), np.sin(yaw)
    forward = np.eye(4)
    forward[:2, :2] = [[c, s], [-s, c]]
    forward[:2, 3] = forward[:2, :2] @ [-dx, 0.0]
    return forward


def inputs(k: int, motion: np.ndarray | None = None) -> FrameInputs:
    m = np.eye(4) if motion is None else motion
    return FrameInputs(k, m, np.tile(m, (10, 1, 1)), horizon=10)


def detections(k: int, rows: list[list[float]], probability: float = 0.9) -> list[Detections]:
    bev = np.array(rows, dtype=float).reshape(-1, 5)
    n = len(bev)
    return [Detections(k, Boxes(bev), np.zeros(n), np.full(n, probability), np.tile(NOISE, (n, 1, 1)), "test")]


def make(**values: object) -> PDFMHT:
    return persistbench_trackers()[0].build(values)


def test_a_steadily_detected_car_keeps_one_label() -> None:
    tracker = make()
    labels = set()
    for k in range(20):
        est = tracker.step(inputs(k), detections(k, [[20.0 + 0.5 * k, 2.0, 0.0, 2.0, 0.9]]))
        labels.update(est.track_id.tolist())
    assert labels == {1}
    assert est.boxes.bev[0, 0] == pytest.approx(29.5, abs=0.3)


def test_speed_is_estimated_and_predicted_one_second_ahead() -> None:
    tracker = make()
    for k in range(30):  # 10 m/s straight ahead
        est = tracker.step(inputs(k), detections(k, [[10.0 + 1.0 * k, 0.0, 0.0, 2.0, 0.9]]))
    assert tracker.slots.mean[0, 5] == pytest.approx(10.0, abs=0.5)
    assert est.predicted[10].bev[0, 0] == pytest.approx(39.0 + 10.0, abs=1.0)


def test_a_static_car_stays_put_in_the_world_while_the_ego_car_drives() -> None:
    tracker = make()
    for k in range(30):  # ego drives 1 m per frame towards a parked car 40 m ahead
        x = 40.0 - k
        est = tracker.step(inputs(k, ego(1.0) if k else None), detections(k, [[x, 3.0, 0.0, 2.0, 0.9]]))
    assert abs(tracker.slots.mean[0, 5]) < 0.5  # no speed over the ground
    assert est.boxes.bev[0, 0] == pytest.approx(11.0, abs=0.3)


def test_misses_in_view_lower_the_score_and_the_track_survives_a_short_gap() -> None:
    tracker = make()
    for k in range(10):
        est = tracker.step(inputs(k), detections(k, [[20.0, 2.0, 0.0, 2.0, 0.9]]))
    before = est.score[0]
    est = tracker.step(inputs(10), [])
    assert len(est) == 1 and est.score[0] < before
    est = tracker.step(inputs(11), detections(11, [[20.0, 2.0, 0.0, 2.0, 0.9]]))
    assert est.track_id.tolist() == [1]


def test_persistent_static_low_score_detection_is_reported_at_its_score_only() -> None:
    tracker = make()
    for k in range(30):
        est = tracker.step(inputs(k), detections(k, [[25.0, -4.0, 0.0, 2.0, 0.9]], probability=0.2))
    assert est.score.max() == pytest.approx(0.2, abs=0.03)


def test_a_moving_low_score_object_becomes_more_genuine() -> None:
    tracker = make()
    for k in range(30):  # 15 m/s: false detections are static, so motion raises genuity
        est = tracker.step(inputs(k), detections(k, [[5.0 + 1.5 * k, 0.0, 0.0, 2.0, 0.9]], probability=0.3))
    assert est.score.max() > 0.45


def test_empty_frames_and_detections_outside_the_grid_give_no_estimates() -> None:
    tracker = make()
    for k in range(5):
        est = tracker.step(inputs(k), [])
        assert len(est) == 0
    est = tracker.step(inputs(5), detections(5, [[80.0, 0.0, 0.0, 2.0, 0.9], [-10.0, 0.0, 0.0, 2.0, 0.9]]))
    assert len(est) == 0


def test_start_sequence_resets_labels_and_occupancy() -> None:
    tracker = make()
    for k in range(5):
        tracker.step(inputs(k), detections(k, [[20.0, 2.0, 0.0, 2.0, 0.9]]))
    tracker.start_sequence(None)
    assert not tracker.slots.alive.any()
    assert np.allclose(tracker.occupancy.values, 1.0)
    est = tracker.step(inputs(0), detections(0, [[20.0, 2.0, 0.0, 2.0, 0.9]]))
    est = tracker.step(inputs(1), detections(1, [[20.0, 2.0, 0.0, 2.0, 0.9]]))
    assert est.track_id.tolist() == [1]


def test_many_crowded_detections_never_exceed_the_slot_capacity() -> None:
    tracker = make(n_objects=20)
    rng = np.random.default_rng(0)
    for k in range(10):
        rows = [[x, y, 0.0, 2.0, 0.9] for x, y in zip(rng.uniform(5, 45, 60), rng.uniform(-3, 3, 60), strict=True)]
        est = tracker.step(inputs(k), detections(k, rows))
        assert tracker.slots.alive.sum() <= 20
        assert np.all(np.isfinite(est.boxes.bev))


def test_mht_with_one_hypothesis_matches_the_single_hypothesis_tracker() -> None:
    from plugins.trackers.pdfmht import mht

    single, multi = make(), make()
    multi.association = multi.camera.association = mht.MurtyMHT(multi.params, multi.rules, multi.slots, 1)
    multi.start_sequence(None)
    rng = np.random.default_rng(1)
    for k in range(25):
        rows = [[20.0 + 0.8 * k, 2.0, 0.0, 2.0, 0.9], [35.0, -5.0, 0.0, 2.0, 0.9]]
        rows += [[rng.uniform(8, 40), rng.uniform(-8, 8), 0.0, 2.0, 0.9]]
        a = single.step(inputs(k), detections(k, rows, 0.6))
        b = multi.step(inputs(k), detections(k, rows, 0.6))
        order_a, order_b = np.argsort(a.boxes.bev[:, 0]), np.argsort(b.boxes.bev[:, 0])
        np.testing.assert_allclose(a.boxes.bev[order_a], b.boxes.bev[order_b], atol=1e-9)
        np.testing.assert_allclose(a.score[order_a], b.score[order_b], atol=1e-9)


def test_mht_keeps_several_hypotheses_and_reports_valid_estimates() -> None:
    tracker = make(hypotheses=10)
    for k in range(15):  # two cars close together: ambiguous associations
        rows = [[20.0 + 0.5 * k, 0.0, 0.0, 2.0, 0.9], [20.5 + 0.5 * k, 2.2, 0.0, 2.0, 0.9]]
        est = tracker.step(inputs(k), detections(k, rows if k % 4 else rows[:1], 0.7))
    assert 1 < len(tracker.association.hypotheses.cost) <= 10
    assert len(est) == 2 and len(set(est.track_id.tolist())) == 2


def test_unknown_visibility_mode_and_lidar_without_lidar_fail_clearly() -> None:
    with pytest.raises(ConfigError, match="tracks, constant, lidar"):
        PDFMHT(PDFMHTParams(visibility="sonar"))
    tracker = PDFMHT(PDFMHTParams(visibility="lidar"))
    with pytest.raises(ConfigError, match=r"dataset\.lidar=real or dataset\.lidar=simulated"):
        tracker.step(inputs(0), [])
