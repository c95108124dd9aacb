"""The in-place kernels of issue 17 give bit for bit what the copy-based code they replaced gave.

Each test rebuilds the former numpy computation on copies and compares exactly (``array_equal``), because the
tracker's outputs must not change by a bit when only its speed changes.
"""

from __future__ import annotations

import math

import numpy as np

from framework.geometry.grid import GridSpec
from plugins.trackers.pdfmht import motion
from plugins.trackers.pdfmht.localisation import _numpy_mean, match_probability, slot_match_probability
from plugins.trackers.pdfmht.slots import Slots
from plugins.trackers.pdfmht.subgrid import gaussian_to_subgrid, object_visibility, slot_subgrid, slot_visibility

SPEC = GridSpec()


def _state(rng: np.random.Generator, k: int = 30) -> tuple[np.ndarray, np.ndarray]:
    mean = np.column_stack([rng.uniform(5, 50, k), rng.uniform(-15, 15, k), rng.uniform(-math.pi, math.pi, k),
                            rng.uniform(1, 3, k), rng.uniform(0.5, 1.2, k), rng.uniform(-5, 15, k),
                            rng.uniform(-0.3, 0.3, k)])
    a = rng.normal(size=(k, 7, 7)) * 0.3
    return mean, a @ a.transpose(0, 2, 1) + 0.05 * np.eye(7)


def test_numpy_mean_sums_like_numpy() -> None:
    rng = np.random.default_rng(0)
    for n in (3, 8, 13, 48, 128):
        e = -rng.uniform(0, 1, (200, n)) * 10.0 ** rng.uniform(-8, 0, (200, 1))
        expected = (-e).mean(axis=1)
        got = np.array([_numpy_mean(row) for row in e])
        assert np.array_equal(got, expected), n


def test_match_probability_of_slots_reads_in_place() -> None:
    rng = np.random.default_rng(1)
    mean, cov = _state(rng)
    rows = np.array([3, 0, 17, 29])
    expected = match_probability(mean[rows, 2], cov[rows, :2, :2], 2.04, 0.82)
    assert np.array_equal(slot_match_probability(mean[:, 2], cov, rows, 2.04, 0.82), expected)


def test_subgrid_and_visibility_of_slots_read_in_place() -> None:
    rng = np.random.default_rng(2)
    mean, cov = _state(rng)
    rows = np.array([1, 4, 5, 20])
    centre, probs = slot_subgrid(mean, cov, rows, SPEC)
    ref_centre, ref_probs = gaussian_to_subgrid(mean[rows, :2], cov[rows, :2, :2], SPEC)
    assert np.array_equal(centre, ref_centre) and np.array_equal(probs, ref_probs)
    vis = rng.uniform(0, 1, SPEC.shape)
    expected = np.zeros(len(mean))
    expected[rows] = object_visibility(ref_centre, ref_probs, vis)
    assert np.array_equal(slot_visibility(centre, probs, vis, rows, len(mean)), expected)


def test_predict_rows_ahead_is_the_copy_based_prediction() -> None:
    rng = np.random.default_rng(3)
    mean, cov = _state(rng)
    rows = np.array([2, 7, 11])
    future = np.tile(np.eye(4), (10, 1, 1))
    future[:, 0, 3] = 1.1
    q2dt = np.square([0.4, 0.4, 0.1, 0.2, 0.15, 1.7, 0.3]) * 0.1
    m, p = mean[rows].copy(), cov[rows].copy()
    p[:, 2, :] *= 0.5
    p[:, :, 2] *= 0.5
    motion.predict_ahead(m, p, future, 0.1, q2dt, 6.69)
    m[:, 3:5] = np.abs(m[:, 3:5])
    before = mean.copy(), cov.copy()
    assert np.array_equal(motion.predict_rows_ahead(mean, cov, rows, future, 0.5, 0.1, q2dt, 6.69), m[:, :5])
    assert np.array_equal(mean, before[0]) and np.array_equal(cov, before[1])  # the state is not touched


def test_update_pairs_is_update_of_the_picked_detections() -> None:
    rng = np.random.default_rng(4)
    mean, cov = _state(rng)
    z = mean[[5, 9, 12], :5] + rng.normal(size=(3, 5)) * 0.2
    r = np.tile(np.diag([0.3, 0.3, 0.05, 0.1, 0.1]), (3, 1, 1))
    slots, cols = np.array([12, 5]), np.array([2, 0])
    m1, c1, m2, c2 = mean.copy(), cov.copy(), mean.copy(), cov.copy()
    motion.update(m1, c1, slots, z[cols], r[cols], 0.8)
    motion.update_pairs(m2, c2, slots, cols, z, r, 0.8)
    assert np.array_equal(m1, m2) and np.array_equal(c1, c2)


def test_slot_lists_are_the_numpy_masks() -> None:
    s = Slots(8)
    s.exist[:] = [0.0, 0.5, 0.05, 0.0, 1.0, 0.3, 0.0, 0.2]
    s.genuity[:] = [1.0, 0.5, 1.0, 1.0, 0.05, 1.0, 1.0, 0.6]
    assert np.array_equal(s.live_slots(), np.flatnonzero(s.alive))
    assert np.array_equal(s.free_slots(), np.flatnonzero(~s.alive))
    assert np.array_equal(s.reported_slots(0.1), np.flatnonzero(s.alive & (s.reported_score > 0.1)))
    member = np.array([True, False, True, True, True, True, False, True])
    assert np.array_equal(s.reported_slots(0.1, member), np.flatnonzero(member & s.alive & (s.reported_score > 0.1)))
    s.label[5] = 7
    s.next_label = 10
    ids, bev, score = s.report_rows(np.array([1, 5, 7]))
    assert ids.tolist() == [10, 7, 11] and s.next_label == 12
    assert np.array_equal(score, s.reported_score[[1, 5, 7]]) and np.array_equal(bev, s.mean[[1, 5, 7], :5])
