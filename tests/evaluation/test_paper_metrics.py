"""Golden tests of the paper's evaluation: hand-computed MOTA, MOTP, ID switches, precision, recall."""

from __future__ import annotations

import numpy as np
import pytest
from evaluation_cases import CALIB, P2, car, ground_truth, table

from framework.evaluation.evaluate import SceneData, evaluate_scenes
from framework.evaluation.metrics.paper import Records, best_operating_point, sequence_records, sweep
from framework.evaluation.prepare import EvalParams, keep_estimates, match_frame, scored_and_ignored
from framework.ground_truth import CAR, DONTCARE, VAN
from framework.types import Boxes

PARAMS = EvalParams()


# Two scored cars for three frames. Track 1 follows car 10 throughout; car 11 is followed by track
# 2, then by track 3 (an ID switch), then missed. Frame 1 also has a false positive (track 4).
LABELS = {f: ground_truth(f, [10, 11], [car(15, 2), car(20, -3)]) for f in range(3)}
ESTIMATES = table([
    (0, 1, car(15.1, 2.0), 0.9), (0, 2, car(20.0, -3.1), 0.8),
    (1, 1, car(15.0, 2.1), 0.9), (1, 3, car(20.2, -3.0), 0.4), (1, 4, car(30.0, 0.0), 0.5),
    (2, 1, car(15.0, 2.0), 0.9),
])


def scene() -> SceneData:
    return SceneData(0, 0, 3, LABELS, CALIB, ESTIMATES)


def test_sweep_gives_hand_computed_curve_on_golden_sequence() -> None:
    metrics, curves, _ = evaluate_scenes([scene()], PARAMS)
    # Records sorted by score: .9 tp ×3, .8 tp, .5 fp, .4 tp+switch; n_gt = 6.
    assert list(curves["threshold"]) == [0.9, 0.8, 0.5, 0.4]
    assert np.allclose(curves["recall"], [3 / 6, 4 / 6, 4 / 6, 5 / 6])
    assert np.allclose(curves["precision"], [1, 1, 4 / 5, 5 / 6])
    assert list(curves["id_switches"]) == [0, 0, 0, 1]
    # MOTA = (2 TP - records - IDSW) / n_gt = 3/6, 4/6, 3/6, 3/6.
    assert np.allclose(curves["mota"], [0.5, 4 / 6, 0.5, 0.5])
    assert metrics["n_gt"] == 6
    assert metrics["mota"] == pytest.approx(100 * 4 / 6)
    assert metrics["threshold"] == 0.8
    assert (metrics["tp"], metrics["fp"], metrics["fn"], metrics["id_switches"]) == (4, 0, 2, 0)


def test_motp_is_mean_bev_iou_of_true_positives_at_best_threshold() -> None:
    from framework.geometry.iou import bev_iou_pairs

    metrics, _, _ = evaluate_scenes([scene()], PARAMS)
    gt = np.array([car(15, 2), car(20, -3), car(15, 2), car(15, 2)])
    est = np.array([car(15.1, 2.0), car(20.0, -3.1), car(15.0, 2.1), car(15.0, 2.0)])
    assert metrics["motp"] == pytest.approx(100 * bev_iou_pairs(gt, est).mean(), abs=1e-4)


def test_switch_needs_a_match_in_the_immediately_previous_frame() -> None:
    # Car 11 matched to track 2 at frame 0, missed at frame 1, matched to track 3 at frame 2: the
    # paper's rule (previous frame must be matched) counts no switch.
    labels = {f: ground_truth(f, [11], [car(20, -3)]) for f in range(3)}
    est = table([(0, 2, car(20, -3), 0.8), (2, 3, car(20, -3), 0.8)])
    metrics, curves, _ = evaluate_scenes([SceneData(0, 0, 3, labels, CALIB, est)], PARAMS)
    assert curves["id_switches"].iloc[-1] == 0
    # ...while the standard CLEAR (last-matched) convention counts it.
    assert metrics["clear_id_switches"] == 1


def test_ignored_ground_truth_matches_are_neither_tp_nor_fp() -> None:
    gt = ground_truth(0, [10, 11], [car(15, 2), car(20, -3)], categories=[CAR, VAN])
    m = match_frame(gt, Boxes(np.array([car(15, 2), car(20, -3)])), np.array([1, 2]), np.array([0.9, 0.9]),
                    CALIB, PARAMS, 0.3)
    assert list(m.est_is_tp) == [True, False]
    assert list(m.est_is_ignored) == [False, True]
    rec = sequence_records([m], 0.7)
    assert len(rec.score) == 1 and rec.n_gt == 1


def test_scored_ground_truth_follows_kitti_hard_difficulty() -> None:
    gt = ground_truth(0, [1, 2, 3], [car(15, 0)] * 3, heights_px=[30.0, 24.0, 60.0], categories=[CAR, CAR, VAN])
    scored, ignored = scored_and_ignored(gt, PARAMS)
    assert list(scored) == [True, False, False]
    assert list(ignored) == [False, True, True]


def test_estimates_outside_view_or_in_dontcare_are_dropped() -> None:
    boxes = Boxes(np.array([car(15, 0), car(10, 14), car(-5, 0), car(15, -3)]))
    # DontCare covering the image box of the last estimate (car at 15 m, 3 m right of the camera).
    from framework.geometry.bev import project_to_image

    bbox, _ = project_to_image(boxes.take(np.array([3])), P2)
    dontcare = bbox + np.array([-5, -5, 5, 5])
    keep = keep_estimates(boxes, dontcare, CALIB, PARAMS)
    assert list(keep) == [True, False, False, False]


def test_matching_prefers_higher_score_among_overlapping_estimates() -> None:
    gt = ground_truth(0, [10], [car(15, 2)])
    m = match_frame(gt, Boxes(np.array([car(15.3, 2), car(15, 2)])), np.array([1, 2]), np.array([0.9, 0.2]),
                    CALIB, PARAMS, 0.3)
    assert list(m.est_is_tp) == [True, False]


def test_reporting_nothing_gives_zero_mota() -> None:
    rec = Records(np.zeros(0), np.zeros(0, bool), np.zeros(0, bool), np.zeros(0, bool), np.zeros(0), n_gt=5)
    best = best_operating_point(sweep(rec), 5)
    assert best["mota"] == 0.0 and best["fn"] == 5


def test_dontcare_rows_are_never_ground_truth() -> None:
    gt = ground_truth(0, [-1], [[0, 0, 0, 0, 0]], categories=[DONTCARE], bbox2d=[[0, 0, 100, 100]])
    scored, ignored = scored_and_ignored(gt, PARAMS)
    assert not scored.any() and not ignored.any()
