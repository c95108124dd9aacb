"""The numba kernels of ``ab3dmot`` and ``none`` equal, bit for bit, the NumPy formulas they replace.

Why: the kernels are a pure speed-up; a result differing in the last bit would change tracks and every
reported number. The references below are the batched NumPy operations of the previous implementation
(same products, same solve), so a kernel or a BLAS that sums in another order fails here.
"""

from __future__ import annotations

import numpy as np
import pytest

from framework.tracking.common import future_motion, move_boxes, positive_score
from framework.types import Boxes, wrap_angle
from plugins.trackers import ab3dmot_kernels as kernels
from plugins.trackers.ab3dmot import orientation_correction
from plugins.trackers.ego_boxes import compose_motion, motion_yaw, moved_and_scored, positive_scores

F = np.eye(10)
F[0, 7] = F[1, 8] = F[2, 9] = 1.0
Q = np.diag([1.0] * 7 + [0.01] * 3)


def random_tracks(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` states and symmetric positive-definite covariances at car-like scales."""
    x = rng.normal(size=(n, 10)) * [20, 20, 1, 4, 2, 1, 1, 1, 1, 0.1]
    x[:, 4:7] = np.abs(x[:, 4:7]) + 0.5
    m = rng.normal(size=(n, 10, 10)) * rng.uniform(0.1, 30)
    return x, m @ m.transpose(0, 2, 1) + np.eye(10)


def rigid_motion(rng: np.random.Generator) -> np.ndarray:
    yaw = rng.uniform(-0.2, 0.2)
    motion = np.eye(4)
    motion[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
    motion[:3, 3] = rng.normal(size=3) * [1.5, 0.3, 0.02]
    return motion


@pytest.mark.parametrize("seed", range(20))
def test_predict_equals_f_p_ft_plus_q(seed: int) -> None:
    rng = np.random.default_rng(seed)
    x, P = random_tracks(rng, int(rng.integers(0, 12)))
    streak = rng.integers(0, 5, len(x))
    since = rng.integers(0, 3, len(x))
    want_x = x @ F.T
    want_x[:, 3] = wrap_angle(want_x[:, 3])
    want_P = F @ P @ F.T + Q
    want_streak = np.where(since > 0, 0, streak)
    kernels.predict(x, P, Q, streak, since)
    assert np.array_equal(x, want_x) and np.array_equal(P, want_P)
    assert np.array_equal(streak, want_streak) and np.array_equal(since, want_streak * 0 + since)


@pytest.mark.parametrize("seed", range(20))
def test_update_equals_batched_numpy_kalman_update(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(1, 12))
    x, P = random_tracks(rng, n)
    tracks = rng.permutation(n)[:int(rng.integers(1, n + 1))].astype(np.int64)
    z = x[tracks, :7] + rng.normal(size=(len(tracks), 7))
    z[:, 3] = rng.uniform(-np.pi, np.pi, len(tracks))

    xt, Pt = x[tracks], P[tracks]                      # the previous implementation, verbatim
    xt[:, 3] = orientation_correction(xt[:, 3], z[:, 3])
    K = np.linalg.solve(Pt[:, :7, :7] + np.eye(7), Pt[:, :7, :]).transpose(0, 2, 1)
    xt = xt + np.einsum("kij,kj->ki", K, z - xt[:, :7])
    xt[:, 3] = wrap_angle(xt[:, 3])
    I_KH = np.eye(10) - K @ np.eye(7, 10)
    Pt = I_KH @ Pt @ I_KH.transpose(0, 2, 1) + K @ K.transpose(0, 2, 1)
    want_x, want_P = x.copy(), P.copy()
    want_x[tracks], want_P[tracks] = xt, Pt

    order = rng.permutation(len(tracks))                # measurements need not be in track order
    z_rows = np.empty_like(z)
    z_rows[order] = z
    kernels.update(x, P, tracks, z_rows, order.astype(np.int64))
    assert np.array_equal(x, want_x) and np.array_equal(P, want_P)


@pytest.mark.parametrize("seed", range(10))
def test_ego_compensation_equals_numpy(seed: int) -> None:
    rng = np.random.default_rng(300 + seed)
    x, _ = random_tracks(rng, seed)                     # 0 to 9 tracks: one row is BLAS gemv in NumPy
    ego = rigid_motion(rng)
    want = x.copy()
    want[:, 0:3] = want[:, 0:3] @ ego[:3, :3].T + ego[:3, 3]
    kernels.compensate_ego(x, ego)
    assert np.array_equal(x, want)


def test_orientation_kernel_equals_numpy_rule() -> None:
    rng = np.random.default_rng(7)
    trk, det = rng.uniform(-8, 8, 5000), rng.uniform(-8, 8, 5000)
    assert np.array_equal(kernels.orientation_correction(trk, det), orientation_correction(trk, det))


@pytest.mark.parametrize("seed", range(10))
def test_prediction_and_motion_equal_the_numpy_helpers(seed: int) -> None:
    rng = np.random.default_rng(200 + seed)
    x, _ = random_tracks(rng, int(rng.integers(0, 10)))
    future = np.stack([rigid_motion(rng) for _ in range(10)])
    ego = rigid_motion(rng)
    known, motion = compose_motion(future, 10)
    assert known and np.array_equal(motion, future_motion(future, 10))
    assert not compose_motion(future[:9], 10)[0]
    back = np.linalg.inv(ego)
    for ego_relative in (False, True):
        velocity = x[:, 7:10]
        if ego_relative:
            velocity = velocity - (x[:, 0:3] - (x[:, 0:3] @ back[:3, :3].T + back[:3, 3]))
        ahead = x[:, :7].copy()
        ahead[:, 0:3] += 10 * velocity
        want = move_boxes(Boxes(*kernels.box_columns(ahead)), motion)
        yaw = float(np.arctan2(motion[1, 0], motion[0, 0]))
        got = Boxes(*kernels.ahead_boxes(x, 10, back, ego_relative, motion, yaw))
        for a, b in ((got.bev, want.bev), (got.z, want.z), (got.half_height, want.half_height)):
            assert np.array_equal(a, b)
    boxes = Boxes(*kernels.box_columns(x))
    raw = rng.normal(size=len(x)) * 10
    yaw = motion_yaw(motion)
    for source in (boxes, Boxes(boxes.bev)):
        z = np.zeros(len(x)) if source.z is None else source.z
        bev, moved_z, score = moved_and_scored(source.bev, z, raw, motion, yaw)
        want = move_boxes(source, motion)
        assert np.array_equal(bev, want.bev) and np.array_equal(score, positive_score(raw))
        if want.has_height:
            assert np.array_equal(moved_z, want.z)
        assert moved_and_scored(source.bev, z, raw, motion, yaw)[0] is not source.bev   # the input is not moved


def test_positive_scores_equal_positive_score() -> None:
    rng = np.random.default_rng(11)
    raw = np.concatenate([rng.uniform(-40, 40, 100_000), [-800.0, -745.0, 0.0, 37.0, 800.0]])
    assert np.array_equal(positive_scores(raw), positive_score(raw))


def test_box_columns_and_measurement_rows_round_trip() -> None:
    rng = np.random.default_rng(3)
    x, _ = random_tracks(rng, 50)
    x[0, 4:7] = -1.0                                    # negative sizes are clipped to zero
    bev, z, hh = kernels.box_columns(x)
    sizes = np.maximum(x[:, 4:7], 0.0)
    assert np.array_equal(bev, np.column_stack([x[:, 0], x[:, 1], wrap_angle(x[:, 3]), sizes[:, 0] / 2,
                                                sizes[:, 1] / 2]))
    assert np.array_equal(z, x[:, 2] + sizes[:, 2] / 2) and np.array_equal(hh, sizes[:, 2] / 2)
    rows = kernels.measurement_rows(bev, z, hh)
    assert np.array_equal(rows, np.column_stack([bev[:, 0], bev[:, 1], z - hh, wrap_angle(bev[:, 2]),
                                                 2 * bev[:, 3], 2 * bev[:, 4], 2 * hh]))


def test_birth_report_delete_lifecycle() -> None:
    def buffers() -> tuple[np.ndarray, ...]:
        x, P = np.full((6, 10), -1.0), np.full((6, 10, 10), -1.0)   # 3 tracks, room for 3 births
        x[:3] = np.arange(30.0).reshape(3, 10)
        P[:3] = np.eye(10)
        counts = np.full((6, 4), -1, np.int64)
        counts[:3] = [[0, 5, 5, 0], [1, 1, 0, 2], [2, 2, 1, 1]]     # id, hits, streak, since
        raw = np.array([1.0, 2.0, 3.0, -1.0, -1.0, -1.0])
        return x, P, counts, raw

    z = np.arange(21.0).reshape(3, 7)
    P0 = np.diag([10.0] * 7 + [10000.0] * 3)
    x, P, counts, raw = buffers()
    old_x = x.copy()
    n, reported = kernels.birth_report_delete(x, P, counts, raw, 3, z, np.array([7.0, 8.0, 9.0]),
                                              np.array([1], np.int64), 3, P0, False, 2, 2)
    assert n == 4 and reported.tolist() == [0, 1]       # track 1 too old, births have one hit < min_hits
    assert counts[:n].tolist() == [[0, 5, 5, 0], [2, 2, 1, 1], [3, 1, 1, 0], [4, 1, 1, 0]]
    assert np.array_equal(x[:2], old_x[[0, 2]]) and np.array_equal(x[2:4, :7], z[[0, 2]]) and not x[2:4, 7:].any()
    assert np.array_equal(P[:2], np.stack([np.eye(10)] * 2)) and np.array_equal(P[2:4], np.stack([P0, P0]))
    assert raw[:n].tolist() == [1.0, 3.0, 7.0, 9.0]
    x, P, counts, raw = buffers()
    n, reported = kernels.birth_report_delete(x, P, counts, raw, 3, z, np.zeros(3), np.zeros(0, np.int64), 3,
                                              P0, True, 2, 2)
    assert n == 5 and counts[reported, 0].tolist() == [0, 2, 3, 4, 5]   # report_all (early frames): all kept
