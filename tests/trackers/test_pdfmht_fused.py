"""The fused and allocation-free kernels of issue 17 (session 2) give bit for bit what the code they replaced gave.

Each test computes the former way (the allocating ``np.linalg`` formulas inside numba, the separate kernel
calls, scipy's assignment) and compares exactly (``array_equal``): the tracker's outputs must not change
by a bit when only its speed changes.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit
from scipy.optimize import linear_sum_assignment

from framework.geometry.grid import GridSpec
from plugins.trackers.pdfmht import ahead, frame_kernels, lapack, motion
from plugins.trackers.pdfmht.association import (
    Measurements,
    SingleHypothesis,
    _separate_negatives,
    association_cost,
    best_pairs,
)
from plugins.trackers.pdfmht.integrator import Integrator
from plugins.trackers.pdfmht.localisation import COS, NODES, slot_match_probability
from plugins.trackers.pdfmht.occupancy import OccupancyGrid
from plugins.trackers.pdfmht.params import PDFMHTParams
from plugins.trackers.pdfmht.slots import FIELDS, Slots
from plugins.trackers.pdfmht.subgrid import SUBGRID, slot_subgrid, slot_visibility

SPEC = GridSpec()
Q2DT = np.square([0.4, 0.4, 0.1, 0.2, 0.15, 1.7, 0.3]) * 0.1


def _spd(rng: np.random.Generator, n: int, count: int) -> np.ndarray:
    a = rng.normal(size=(count, n, n)) * 10.0 ** rng.uniform(-1, 1, (count, 1, 1))
    return a @ a.transpose(0, 2, 1) + 0.01 * np.eye(n)


def _state(rng: np.random.Generator, k: int = 30) -> tuple[np.ndarray, np.ndarray]:
    mean = np.column_stack([rng.uniform(5, 50, k), rng.uniform(-15, 15, k), rng.uniform(-math.pi, math.pi, k),
                            rng.uniform(1, 3, k), rng.uniform(0.5, 1.2, k), rng.uniform(-5, 15, k),
                            rng.uniform(-0.3, 0.3, k)])
    return mean, _spd(rng, 7, k) * 0.1


# ------------------------------------------------------------------------------------------- lapack
@njit
def _np_cholesky(a: np.ndarray) -> np.ndarray:
    return np.linalg.cholesky(a)


@njit
def _np_solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.linalg.solve(a, b)


def test_lapack_kernels_are_numbas_np_linalg() -> None:
    rng = np.random.default_rng(0)
    out, work, pivots = np.empty((5, 5)), np.empty((5, 5)), np.empty(5, lapack.F_INT)
    vector, block = np.empty(5), np.empty((7, 5))
    for a in _spd(rng, 5, 300):
        lapack.cholesky_into(a, out)
        assert np.array_equal(out, _np_cholesky(a))
        b, rhs = rng.normal(size=5), rng.normal(size=(5, 7))
        lapack.solve_vector_into(out, b, work, pivots, vector)  # a triangular system, as in the NLL
        assert np.array_equal(vector, _np_solve(out, b))
        lapack.solve_into(a, rhs, work, pivots, block)
        assert np.array_equal(block, _np_solve(a, rhs).T)


def test_lapack_kernels_refuse_what_np_linalg_refuses() -> None:
    out, work, pivots, vector = np.empty((2, 2)), np.empty((2, 2)), np.empty(2, lapack.F_INT), np.empty(2)
    with pytest.raises(np.linalg.LinAlgError, match="not positive definite"):
        lapack.cholesky_into(np.array([[1.0, 2.0], [2.0, 1.0]]), out)
    with pytest.raises(np.linalg.LinAlgError, match="infs or NaNs"):
        lapack.solve_vector_into(np.eye(2), np.array([1.0, np.nan]), work, pivots, vector)
    with pytest.raises(np.linalg.LinAlgError, match="singular"):
        lapack.solve_vector_into(np.zeros((2, 2)), np.ones(2), work, pivots, vector)


@njit
def _former_pair_nll(mean, cov, k, z, r, b, gate2, flip_tolerance, flip_cost):
    d = np.empty(5)
    for i in range(5):
        d[i] = z[b, i] - mean[k, i]
    d[2], flipped = motion._angle_residual(d[2], flip_tolerance)
    for i in range(5):
        if d[i] * d[i] > gate2 * (cov[k, i, i] + r[b, i, i]):
            return motion.GATED
    chol = np.linalg.cholesky(cov[k, :5, :5] + r[b])
    y = np.linalg.solve(chol, d)
    logdet = 0.0
    for i in range(5):
        logdet += 2.0 * math.log(chol[i, i])
    return 0.5 * (np.dot(y, y) + logdet + 5.0 * motion.LOG_2PI + (flip_cost if flipped else 0.0))


@njit
def _former_peak_nll(r):
    out = np.empty(r.shape[0])
    for b in range(r.shape[0]):
        chol = np.linalg.cholesky(2.0 * r[b])
        logdet = 0.0
        for i in range(5):
            logdet += 2.0 * math.log(chol[i, i])
        out[b] = 0.5 * (logdet + 5.0 * motion.LOG_2PI)
    return out


@njit
def _former_update(mean, cov, rows, z, r, flip_tolerance):
    d = np.empty(5)
    for a in range(rows.shape[0]):
        k = rows[a]
        p = cov[k]
        for i in range(5):
            d[i] = z[a, i] - mean[k, i]
        dth = (d[2] + math.pi) % motion.TWO_PI - math.pi
        if dth > math.pi - flip_tolerance:
            dth -= math.pi
        elif dth < -math.pi + flip_tolerance:
            dth += math.pi
        d[2] = dth
        top = np.ascontiguousarray(p[:5, :])
        s = top[:, :5] + r[a]
        gain = np.ascontiguousarray(np.linalg.solve(s, top).T)
        mean[k] += gain @ d
        cov[k] = p - gain @ top
        cov[k] = 0.5 * (cov[k] + cov[k].T)
        for i in (3, 4):
            if mean[k, i] < 0:
                mean[k, i] = -mean[k, i]
                for j in range(7):
                    if j != i:
                        cov[k, i, j] = -cov[k, i, j]
                        cov[k, j, i] = -cov[k, j, i]
        mean[k, 2] = motion.wrap_angle(mean[k, 2])


def test_nll_and_update_are_the_allocating_formulas() -> None:
    rng = np.random.default_rng(1)
    mean, cov = _state(rng)
    z = mean[rng.integers(0, len(mean), 12), :5] + rng.normal(size=(12, 5)) * 0.5
    z[:4, 2] += math.pi  # flipped headings
    r = _spd(rng, 5, 12) * 0.05
    rows = np.arange(len(mean))
    got = motion.nll_matrix(mean, cov, rows, z, r, 16.0, 0.8, 2.0)
    expected = np.array([[_former_pair_nll(mean, cov, k, z, r, b, 16.0, 0.8, 2.0) for b in range(12)] for k in rows])
    assert (got < motion.GATED).sum() > 10 and np.array_equal(got, expected)
    assert np.array_equal(motion.peak_nll_of_doubled_noise(r), _former_peak_nll(r))
    slots = np.array([3, 17, 8, 25])
    m1, c1, m2, c2 = mean.copy(), cov.copy(), mean.copy(), cov.copy()
    motion.update(m1, c1, slots, z[:4], r[:4], 0.8)
    _former_update(m2, c2, slots, z[:4], r[:4], 0.8)
    assert np.array_equal(m1, m2) and np.array_equal(c1, c2)


@njit
def _former_damping(mean, cov, alive, damping_variance):
    """The turn-rate damping step of ``motion.predict`` as it was (every product and division of c cᵀ / g)."""
    col = np.empty(7)
    for k in range(mean.shape[0]):
        if not alive[k]:
            continue
        p = cov[k]
        gain_den = p[6, 6] + damping_variance
        innovation = -mean[k, 6]
        for i in range(7):
            col[i] = p[i, 6]
        for i in range(7):
            mean[k, i] += col[i] / gain_den * innovation
            for j in range(7):
                p[i, j] -= col[i] * col[j] / gain_den


def test_prediction_damping_is_the_full_outer_product() -> None:
    rng = np.random.default_rng(9)
    mean, cov = _state(rng)
    mean[:, 5] = np.abs(mean[:, 5])  # no backward-motion flip
    cov[:5] += rng.normal(size=(5, 7, 7)) * 1e-3  # not quite symmetric: the two halves are updated alike anyway
    alive = np.ones(len(mean), np.bool_)
    q2dt = np.zeros(7)
    m1, c1 = mean.copy(), cov.copy()
    motion.predict(m1, c1, alive, 0.0, q2dt, 6.69)  # dt = 0, no noise: the motion step changes nothing but θ's wrap
    m2, c2 = mean.copy(), cov.copy()
    _former_damping(m2, c2, alive, 6.69)
    m2[:, 2] = (m2[:, 2] + math.pi) % motion.TWO_PI - math.pi
    assert np.array_equal(m1, m2) and np.array_equal(c1, c2)


def test_boxes_ahead_are_the_full_predictions_boxes() -> None:
    """Including objects that turn, drive backwards (the heading flip) and egos that turn."""
    rng = np.random.default_rng(10)
    for trial in range(20):
        mean, cov = _state(rng, 25)
        mean[:8, 5] = rng.uniform(-12, -3, 8)  # some flip on the first step
        mean[:, 6] = rng.normal(0, 0.5, 25)
        future = np.tile(np.eye(4), (int(rng.integers(1, 12)), 1, 1))
        yaw = rng.normal(0, 0.05, len(future))
        future[:, 0, 0], future[:, 0, 1], future[:, 1, 0], future[:, 1, 1] = (np.cos(yaw), -np.sin(yaw), np.sin(yaw),
                                                                               np.cos(yaw))
        future[:, :2, 3] = rng.normal(0, 1, (len(future), 2))
        rows = rng.permutation(25)[: int(rng.integers(0, 25))]
        before = mean.copy(), cov.copy()
        out = np.empty((len(rows), 5))
        ahead.boxes_ahead(mean, cov, rows, future, 0.5, 0.1, Q2DT, 6.69, out)
        assert np.array_equal(out, motion.predict_rows_ahead(mean, cov, rows, future, 0.5, 0.1, Q2DT, 6.69)), trial
        assert np.array_equal(mean, before[0]) and np.array_equal(cov, before[1])


# ------------------------------------------------------------------------------------------- assignment
def _scipy_pairs(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rows, cols = linear_sum_assignment(np.minimum(cost, 0.0))
    good = cost[rows, cols] < 0
    return rows[good], cols[good]


def test_best_pairs_shortcut_is_scipys_assignment() -> None:
    rng = np.random.default_rng(2)
    shortcuts = 0
    for _ in range(400):
        n, m = rng.integers(1, 9, 2)
        cost = rng.choice([motion.GATED, 0.0, 3.0], size=(n, m)) + rng.uniform(0, 1, (n, m))
        for a, b in zip(rng.permutation(n), rng.permutation(m), strict=False):  # separate negatives
            if rng.uniform() < 0.7:
                cost[a, b] = -rng.uniform(0.01, 20)
        if rng.uniform() < 0.3:  # sometimes two negatives in a row or a column: scipy decides
            cost[rng.integers(n), rng.integers(m)] = -rng.uniform(0.01, 20)
        shortcuts += bool(_separate_negatives(cost)[2])
        got, expected = best_pairs(cost), _scipy_pairs(cost)
        assert np.array_equal(got[0], expected[0]) and np.array_equal(got[1], expected[1])
    assert 100 < shortcuts < 400


def test_best_pairs_leaves_near_ties_and_non_finite_costs_to_scipy() -> None:
    assert _separate_negatives(np.array([[-1.0, 0.0], [0.0, 3.0]]))[2]
    assert not _separate_negatives(np.array([[-1.0, -2.0], [0.0, 3.0]]))[2]  # a shared row
    assert not _separate_negatives(np.array([[-20.0, 0.0], [0.0, -1e-12]]))[2]  # within rounding of the sum
    assert not _separate_negatives(np.array([[-1.0, np.nan]]))[2]
    with pytest.raises(ValueError):
        best_pairs(np.array([[-1.0, np.nan]]))  # scipy's refusal, as before


# ------------------------------------------------------------------------------------------- the tracker's steps
def test_occupancy_advance_is_reorient_then_predict() -> None:
    rng = np.random.default_rng(3)
    a, b = OccupancyGrid(SPEC), OccupancyGrid(SPEC)
    for _ in range(30):
        yaw = rng.normal(0, 0.03)
        ego = np.eye(4)
        ego[:2, :2] = [[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]]
        ego[:2, 3] = [-rng.uniform(0, 1.5), rng.normal(0, 0.2)]
        assert a.advance(ego) == b.reorient(ego)
        b.predict()
        assert np.array_equal(a.values, b.values)
        v = rng.uniform(0, 1, SPEC.shape)
        a.observe(v)
        b.observe(v)
    with pytest.raises(ValueError, match="NaN"):
        a.advance(np.full((4, 4), np.nan))
    with pytest.raises(ValueError, match="shape"):
        a.advance(np.eye(3))


@njit
def _former_mixing(occ, pad, kernel, entry):
    nx, ny = occ.shape
    kx, ky = kernel.shape
    hx, hy = kx // 2, ky // 2
    for i in range(nx):
        for j in range(ny):
            pad[i + hx, j + hy] = occ[i, j]
    for i in range(nx):
        for j in range(ny):
            acc = entry
            for a in range(kx):
                for b in range(ky):
                    acc += kernel[a, b] * pad[i + a, j + b]
            occ[i, j] = acc


def test_vectorised_mixing_is_the_tile_by_tile_loop() -> None:
    rng = np.random.default_rng(4)
    grid = OccupancyGrid(SPEC)
    grid.observe(rng.uniform(0, 1, SPEC.shape))
    expected = np.array(grid.values)
    pad = np.full((SPEC.nx + 2, SPEC.ny + 2), 1.0)
    _former_mixing(expected, pad, np.asarray(grid.params.kernel, np.float64), grid.params.entry)
    for i, j in grid.params.host_tiles:
        expected[i, j] = 0.0
    grid.predict()
    assert np.array_equal(grid.values, expected)


def _slots(rng: np.random.Generator, capacity: int = 30, live: int = 20) -> Slots:
    s = Slots(capacity)
    s.mean, s.cov = _state(rng, capacity)
    for name in FIELDS:
        getattr(s, name)[:] = rng.uniform(0.05, 1.0, capacity)
    s.count[:] = rng.integers(0, 15, capacity)
    s.exist[rng.permutation(capacity)[live:]] = 0.0
    s.label[:] = rng.integers(0, 4, capacity)
    return s


def test_predict_frame_is_motion_rules_and_check_in_turn() -> None:
    rng = np.random.default_rng(5)
    params = PDFMHTParams(false_survival=0.99)
    rules = Integrator(params)
    ego = np.eye(4)
    ego[:2, 3] = [-1.0, 0.1]
    for _ in range(5):
        s = _slots(rng)
        s.cov[3] = np.diag([100.0, 1.0, 0.1, 0.1, 0.1, 1.0, 0.1])  # one object too uncertain to keep
        s.mean[4, 0] = 500.0  # one out of range
        s.exist[3:5], s.mean[3, :2] = 0.5, (30.0, 0.0)
        ref = s.take(np.arange(s.capacity))
        live, recycle = frame_kernels.predict_frame(s.mean, s.cov, s.exist, s.genuity, s.detectability, s.score_rms,
                                                    s.stationary, ego, 0.1, Q2DT, 6.69, 8.0, *rules.predict_constants)
        motion.predict_slots(ref.mean, ref.cov, ref.exist, ego, 0.1, Q2DT, 6.69)
        rules.predict(ref)
        ref_live, ref_recycle = motion.check_slots(ref.mean, ref.cov, ref.exist, 8.0)
        assert np.array_equal(live, ref_live) and np.array_equal(recycle, ref_recycle) and recycle.any()
        for name in ("mean", "cov", *FIELDS):
            assert np.array_equal(getattr(s, name), getattr(ref, name)), name


def test_view_kernel_is_subgrid_then_visibility() -> None:
    rng = np.random.default_rng(6)
    mean, cov = _state(rng)
    vis = rng.uniform(0, 1, SPEC.shape)
    for rows in (np.array([1, 4, 5, 20]), np.zeros(0, np.int64)):
        centre, probs, obj_vis = np.empty((len(rows), 2), np.int64), np.empty((len(rows), SUBGRID, SUBGRID)), \
            np.full(len(mean), 7.0)
        frame_kernels.view_kernel(mean, cov, rows, SPEC.x0, SPEC.y0, SPEC.tile, vis, centre, probs, obj_vis)
        ref_centre, ref_probs = slot_subgrid(mean, cov, rows, SPEC)
        assert np.array_equal(centre, ref_centre) and np.array_equal(probs, ref_probs)
        assert np.array_equal(obj_vis, slot_visibility(ref_centre, ref_probs, vis, rows, len(mean)))


def test_report_kernels_are_the_separate_report_steps() -> None:
    rng = np.random.default_rng(7)
    s = _slots(rng)
    s.next_label = 5
    ref = s.take(np.arange(s.capacity))
    rows = s.reported_slots(0.1)
    n = len(rows)
    future = np.tile(np.eye(4), (10, 1, 1))
    future[:, 0, 3] = -1.1
    ids, bev, score, exponents = np.empty(n, np.int64), np.empty((n, 5)), np.empty(n), np.empty((n, NODES))
    s.next_label = frame_kernels.report_kernel(s.label, s.mean, s.cov, s.exist, s.genuity, rows, s.next_label, ids,
                                               bev, score, exponents, 2.04, 0.82, COS)
    ahead = np.empty((n, 5))
    frame_kernels.finish_report(np.expm1(exponents), score, s.mean, s.cov, rows, future, 0.5, 0.1, Q2DT, 6.69, ahead)
    ref_ids, ref_bev, ref_score = ref.report_rows(rows)
    ref_score = ref_score * slot_match_probability(ref.mean[:, 2], ref.cov, rows, 2.04, 0.82)
    assert n > 5 and s.next_label == ref.next_label and np.array_equal(s.label, ref.label)
    assert np.array_equal(ids, ref_ids) and np.array_equal(bev, ref_bev) and np.array_equal(score, ref_score)
    assert np.array_equal(ahead, motion.predict_rows_ahead(ref.mean, ref.cov, rows, future, 0.5, 0.1, Q2DT, 6.69))


@pytest.mark.parametrize(("capacity", "genuity"), [(40, True), (40, False), (22, True)])
def test_fused_single_hypothesis_update_is_the_step_by_step_one(capacity: int, genuity: bool) -> None:
    """Capacity 22 with 20 live objects and up to 6 new detections makes the tracker prune (the fallback)."""
    rng = np.random.default_rng(8)
    params = PDFMHTParams(n_objects=capacity, genuity=genuity)
    rules = Integrator(params)
    births = 0
    for _ in range(20):
        s = _slots(rng, capacity)
        s.cov[:] *= 10.0  # wide enough that many pairs pass the gate
        ref = s.take(np.arange(capacity))
        ref.lasers = {}
        live = s.live_slots()
        m = int(rng.integers(0, 9))
        picked = rng.choice(live, min(m, 3), replace=False)
        far = m - len(picked)
        bev = np.concatenate([s.mean[picked, :5] + rng.normal(size=(len(picked), 5)) * 0.3,
                              np.column_stack([rng.uniform(5, 50, far), rng.uniform(-15, 15, far),
                                               rng.uniform(-3, 3, (far, 3))])])
        z = Measurements(bev, rng.uniform(0.05, 1, m), _spd(rng, 5, m) * 0.1, rng.uniform(0.01, 1.5, m))
        obj_vis = rng.uniform(0, 1, capacity)
        fast, step = SingleHypothesis(params, rules, s), SingleHypothesis(params, rules, ref)
        got = fast.update(z, obj_vis)
        rows = ref.live_slots()
        pair_rows, pair_cols = best_pairs(association_cost(ref, rules, rows, z, obj_vis)[0])
        expected = step._apply(rows, pair_rows, pair_cols, z, obj_vis, None)
        assert np.array_equal(got[0], expected[0]) and np.array_equal(got[1], expected[1])
        for name in ("mean", "cov", "label", *FIELDS):
            assert np.array_equal(getattr(s, name), getattr(ref, name)), name
        births += int((s.count == 1).sum())
    assert births > 10


def test_negative_only_cost_keeps_every_negative_entry_and_the_assignment() -> None:
    """The single hypothesis skips solving pairs whose cost is certainly ≥ 0; what it assigns must not change."""
    rng = np.random.default_rng(11)
    params = PDFMHTParams()
    rules = Integrator(params)
    skipped = negatives = 0
    for _ in range(30):
        s = _slots(rng, 40)
        s.cov[:] *= rng.uniform(1, 30)
        live = s.live_slots()
        m = int(rng.integers(1, 9))
        bev = s.mean[rng.choice(live, m), :5] + rng.normal(size=(m, 5)) * rng.uniform(0.1, 2)
        z = Measurements(bev, rng.uniform(0.05, 1, m), _spd(rng, 5, m) * 0.1, rng.uniform(0.01, 1.5, m))
        obj_vis = rng.uniform(0, 1, 40)
        exact, gated = association_cost(s, rules, live, z, obj_vis)
        quick, _ = association_cost(s, rules, live, z, obj_vis, negative_only=True)
        negative = exact < 0
        assert np.array_equal(quick[negative], exact[negative]) and (quick[~negative] >= 0).all()
        assert ((quick == exact) | ((quick == 0.0) & ~negative)).all()
        skipped += int(((quick == 0.0) & (exact != 0.0) & ~gated).sum())
        negatives += int(negative.sum())
        for got, expected in zip(best_pairs(quick), best_pairs(exact), strict=True):
            assert np.array_equal(got, expected)
    assert skipped > 20 and negatives > 20
