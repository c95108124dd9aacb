"""Facts from the paper's text, checked against our PDFMHT integrator and tracker (paper §IV)."""

from __future__ import annotations

import numpy as np
import pytest

from framework.types import Boxes, Detections, FrameInputs
from plugins.trackers.pdfmht.integrator import Integrator
from plugins.trackers.pdfmht.params import PDFMHTParams
from plugins.trackers.pdfmht.slots import Slots
from plugins.trackers.pdfmht.tracker import PDFMHT


def one_slot_at_20m() -> Slots:
    """One object slot whose predicted position is 20 m ahead, standing still (inside the region of interest)."""
    state = Slots(1)
    state.mean[0, 0] = 20.0
    return state


def integrator_after_misses(params: PDFMHTParams, misses: int) -> float:
    rules, state = Integrator(params), one_slot_at_20m()
    slot = np.array([0])
    rules.born(state, slot, np.array([0.999]), np.array([1.0]))
    rules.matched(state, slot, np.array([1.0]))
    state.exist[:] = 0.999
    for _ in range(misses):
        rules.predict(state)
        rules.missed(state, slot, np.array([1.0]))
    return float(state.exist[0])


def test_independent_misses_drop_existence_to_about_0_11_after_three() -> None:
    # Paper §IV-A: R = 0.999, independent misses with 1 − P_D = 0.05 → existence ≈ 0.11.
    params = PDFMHTParams(detectability=False, detectability_steady_state=0.95, no_detectability_ratio=1.0,
                          survival=1.0)
    assert integrator_after_misses(params, 3) == pytest.approx(0.111, abs=0.002)


def test_persistent_detectability_keeps_existence_near_0_875_after_three_misses() -> None:
    # Paper §IV-A: steady state 0.95 with a one-step half-life (a = 0.5) → existence 0.875.
    params = PDFMHTParams(detectability=True, detectability_steady_state=0.95, detectability_timestep_ratio=0.5,
                          survival=1.0)
    assert integrator_after_misses(params, 3) == pytest.approx(0.875, abs=0.003)


def frame(k: int, probability: float) -> tuple[FrameInputs, list[Detections]]:
    inputs = FrameInputs(k, np.eye(4), np.tile(np.eye(4), (10, 1, 1)), horizon=10)
    box = Boxes(np.array([[20.0, 1.0, 0.0, 2.0, 0.9]]))
    det = Detections(k, box, np.array([0.0]), np.array([probability]),
                     np.diag(np.square([0.4, 0.4, 0.2, 0.5, 0.25]))[None], "test")
    return inputs, [det]


def reported_after(params: PDFMHTParams, n: int, probability: float) -> float:
    tracker = PDFMHT(params)
    tracker.start_sequence(None)
    est = None
    for k in range(n):
        est = tracker.step(*frame(k, probability))
    return float(est.score.max()) if len(est) else 0.0


def test_persistent_low_score_detections_become_a_confident_track_without_genuity() -> None:
    # Paper §IV-B: four detections of score 0.15, false-or-undetected likelihood ratio 0.01:
    # if false objects are not tracked, the object ends at existence 0.15⁴ / (0.15⁴ + 0.01³) ≈ 0.998.
    assert pytest.approx(0.998, abs=0.0005) == 0.15**4 / (0.15**4 + 0.01**3)
    no_genuity = reported_after(PDFMHTParams(genuity=False, no_genuity_min_probability=0.0), 4, 0.15)
    assert no_genuity >= 0.99


def test_genuity_keeps_a_static_low_score_object_at_its_score() -> None:
    # With genuity, the same static object is reported as P(exists ∧ genuine) ≈ its mean score.
    with_genuity = reported_after(PDFMHTParams(genuity=True), 4, 0.15)
    assert with_genuity == pytest.approx(0.15, abs=0.02)


def test_detectability_chain_half_life_is_half_a_step_with_authors_values() -> None:
    # SPEC §1.5: d ← 0.25·d + 0.7425 with the authors' a = 0.75 and d* = 0.99.
    rules, state = Integrator(PDFMHTParams()), one_slot_at_20m()
    rules.born(state, np.array([0]), np.array([1.0]), np.array([0.9]))
    state.detectability[:] = 0.0
    rules.predict(state)
    assert state.detectability[0] == pytest.approx(0.7425)


def test_the_pruning_weight_of_a_match_counts_the_detection_score_once() -> None:
    """Issue 15: the weight g·p / (g·p + (1 − g)(1 − p)) must use the genuity *before* this detection's update;
    the updated genuity already holds p, and reusing it counted the score twice."""
    rules, state = Integrator(PDFMHTParams()), Slots(1)
    slot = np.array([0])
    rules.born(state, slot, np.array([0.9]), np.array([0.6]))
    prior = float(state.genuity[0])
    p = np.array([0.8])
    weight = float(rules.matched(state, slot, p)[0])
    assert weight == pytest.approx(prior * 0.8 / (prior * 0.8 + (1 - prior) * 0.2))
    assert float(state.genuity[0]) != pytest.approx(prior)  # the update did move genuity
    twice = float(rules.prune_weight_match(state, slot, p)[0])  # what the old order computed
    assert twice != pytest.approx(weight)
