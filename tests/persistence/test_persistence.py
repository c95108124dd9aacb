"""Detector-failure persistence analysis: streaks, the Markov fit and its tests, false tracks, outputs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from framework.evaluation.prepare import EvalParams
from framework.kitti.calib import read_calibration
from framework.kitti.layout import default_root
from framework.kitti.poses import load_ego_poses
from framework.persistence.collect import stack_batches
from framework.persistence.false_tracks import (
    FalseDetections,
    auc,
    link,
    scene_tracks,
    survival_mle,
    to_world,
    world_from_motions,
)
from framework.persistence.misses import (
    analyse_misses,
    build_segments,
    likelihood_ratio_test,
    miss_runs,
    miss_statistics,
    object_counts,
    permutation_test,
    runs,
)
from framework.persistence.report import FITTED_RANGES, analyse_persistence, load_fitted, write_fitted
from framework.runner import RunSettings
from framework.types import Boxes, Detections, SequenceInfo


def markov_indicators(n_objects: int, length: int, p11: float, p01: float, seed: int) -> tuple[np.ndarray, ...]:
    """(object, frame, detected) of ``n_objects`` two-state chains started in their steady state."""
    rng = np.random.default_rng(seed)
    x = np.empty((n_objects, length), bool)
    x[:, 0] = rng.random(n_objects) < p01 / (1 - p11 + p01)
    for t in range(1, length):
        x[:, t] = rng.random(n_objects) < np.where(x[:, t - 1], p11, p01)
    obj, frame = np.meshgrid(np.arange(n_objects), np.arange(length), indexing="ij")
    return obj.ravel(), frame.ravel(), x.ravel()


# --- streak extraction --------------------------------------------------------------------------


@pytest.mark.parametrize(("detected", "expected"), [
    ([], []),
    ([1, 1, 1], []),
    ([0, 0, 0], [3]),
    ([0], [1]),
    ([0, 1, 1, 0, 0, 1, 0], [1, 2, 1]),
    ([1, 0, 0, 0, 1], [3]),
])
def test_miss_runs_edge_cases(detected: list[int], expected: list[int]) -> None:
    assert miss_runs(np.array(detected, bool)).tolist() == expected


def test_a_gap_in_scored_frames_splits_a_streak_and_objects_never_merge() -> None:
    # Object 7: frames 0-2 then 4-5 (frame 3 not scored); misses at 2 and 4 are two streaks of 1.
    # Object 9 shares frames 0-1 and misses both: its own streak of 2, not joined to object 7's.
    obj = np.array([7, 7, 7, 7, 7, 9, 9])
    frame = np.array([4, 0, 2, 1, 5, 0, 1])  # any order
    detected = np.array([0, 1, 0, 1, 1, 0, 0], bool)
    seg = build_segments(obj, frame, detected)
    assert seg.n_segments == 3 and seg.n_objects == 2
    r = runs(seg)
    miss = ~r.value
    assert sorted(r.length[miss].tolist()) == [1, 1, 2]
    # Streak at frame 2 ends its segment, the one at 4 starts one, object 9's spans its whole segment.
    assert not r.interior[miss].any()
    counts = object_counts(seg).sum(axis=0)
    stats = miss_statistics(counts)
    # Pairs only within segments: (0,1), (1,2), (4,5) for object 7 and (0,1) for object 9.
    assert stats["n_pairs"] == 4
    assert stats["p11"] == pytest.approx(1 / 2) and stats["p01"] == pytest.approx(1 / 2)


def test_interior_streaks_are_those_not_touching_a_segment_end() -> None:
    seg = build_segments(np.zeros(8), np.arange(8), np.array([0, 1, 0, 0, 1, 1, 0, 1], bool))
    r = runs(seg)
    assert r.length[~r.value].tolist() == [1, 2, 1]
    assert r.interior[~r.value].tolist() == [False, True, True]


# --- Markov fit and the persistence tests --------------------------------------------------------


def test_markov_chain_is_recovered_and_its_persistence_detected() -> None:
    p11, p01 = 0.9, 0.3
    seg = build_segments(*markov_indicators(300, 40, p11, p01, seed=1))
    stats, streaks = analyse_misses(seg, n_bootstrap=300, rng=np.random.default_rng(2), n_permutations=300)
    n_hit = stats["n_pairs"] * stats["steady_state_detection"]
    n_miss = stats["n_pairs"] - n_hit
    assert abs(stats["p11"] - p11) < 4 * np.sqrt(p11 * (1 - p11) / n_hit)
    assert abs(stats["p01"] - p01) < 4 * np.sqrt(p01 * (1 - p01) / n_miss)
    # The bootstrap CIs cover the truth; the lag-1 autocorrelation of a chain is p11 − p01.
    for key, truth in (("p11", p11), ("p01", p01), ("autocorrelation", p11 - p01)):
        lo, hi = stats["ci95"][key]
        assert lo < truth < hi, key
    assert stats["autocorrelation"] == pytest.approx(p11 - p01, abs=0.05)
    assert stats["permutation_test"]["p_value"] < 0.01
    assert stats["likelihood_ratio_test"]["p_value"] < 1e-6
    # Streaks last 1/p01 frames on average (truncated at segment ends), far beyond 1/(1 − q).
    assert stats["mean_interior_streak"] == pytest.approx(1 / p01, rel=0.1)
    assert stats["mean_streak"] > 2 * stats["geometric_mean_streak"]
    assert len(streaks) == stats["n_streaks"]
    # PDFMHT's chain reproduces the fitted transitions: P(D|U) = d*·a, P(D|D) = 1 − a + d*·a.
    a, d = stats["timestep_ratio"], stats["d_star"]
    assert d * a == pytest.approx(stats["p01"]) and 1 - a + d * a == pytest.approx(stats["p11"])
    assert stats["correlation_half_life"] == pytest.approx(np.log(0.5) / np.log(stats["p11"] - stats["p01"]))
    assert stats["miss_half_life"] == pytest.approx(np.log(0.5) / np.log(1 - stats["p01"]))


def test_independent_misses_give_no_autocorrelation_and_no_significant_persistence() -> None:
    rng = np.random.default_rng(3)
    n_objects, length = 300, 40
    detected = rng.random(n_objects * length) < 0.8
    obj = np.repeat(np.arange(n_objects), length)
    seg = build_segments(obj, np.tile(np.arange(length), n_objects), detected)
    stats, _ = analyse_misses(seg, n_bootstrap=300, rng=np.random.default_rng(4), n_permutations=300)
    assert abs(stats["autocorrelation"]) < 3 / np.sqrt(stats["n_pairs"])
    lo, hi = stats["ci95"]["autocorrelation"]
    assert lo < 0 < hi
    assert stats["permutation_test"]["p_value"] > 0.05
    assert stats["likelihood_ratio_test"]["p_value"] > 0.05
    assert stats["p11"] == pytest.approx(stats["p01"], abs=0.03)
    # Misses at rate q: mean streak ≈ 1/(1 − q), PDFMHT's a ≈ 1 (no memory).
    assert stats["mean_streak"] == pytest.approx(stats["independent_mean_streak_finite"], rel=0.05)
    assert stats["timestep_ratio"] == pytest.approx(1.0, abs=0.05)


def test_permutation_test_keeps_each_objects_miss_count() -> None:
    """Objects that are always missed are heterogeneity, not persistence: the permutation test is not fooled."""
    rng = np.random.default_rng(5)
    hard = np.zeros((50, 20), bool)  # never detected
    easy = rng.random((250, 20)) < 0.95
    x = np.vstack([hard, easy])
    obj, frame = np.meshgrid(np.arange(300), np.arange(20), indexing="ij")
    seg = build_segments(obj.ravel(), frame.ravel(), x.ravel())
    assert permutation_test(seg, 300, np.random.default_rng(6))["p_value"] > 0.05
    # The pooled LR test counts the hard objects as persistence.
    assert likelihood_ratio_test(object_counts(seg).sum(axis=0))["p_value"] < 1e-6


# --- false tracks ---------------------------------------------------------------------------------


def _pose(x: float, y: float, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.eye(4)
    out[:2, :2] = [[c, -s], [s, c]]
    out[:2, 3] = [x, y]
    return out


def test_false_tracks_in_a_moving_ego_frame_recover_world_positions_and_speeds() -> None:
    n_frames, first = 12, 30
    # Ego drives forward at 10 m/s while turning; world = BEV frame of the first frame.
    ego = [_pose(1.0 * k, 0.05 * k ** 2, 0.03 * k) for k in range(n_frames)]
    motions = np.stack([np.linalg.solve(ego[k], ego[k - 1]) for k in range(1, n_frames)])  # frame k−1 → k
    static = np.array([[20.0, 5.0], [25.0, -4.0], [30.0, 1.0]])
    velocity = np.array([4.0, 3.0])  # 5 m/s
    rows_frame, rows_xy, truth = [], [], []
    for k in range(n_frames):
        world = np.vstack([static, [[15.0, 0.0]] + velocity * 0.1 * k])
        local = (np.linalg.inv(ego[k]) @ np.column_stack([world, np.zeros(4), np.ones(4)]).T).T[:, :2]
        rows_frame.append(np.full(4, first + k))
        rows_xy.append(local)
        truth.append(world)
    frame, xy, truth = np.concatenate(rows_frame), np.vstack(rows_xy), np.vstack(truth)
    world = world_from_motions(motions)
    np.testing.assert_allclose(to_world(xy, frame - first, world), truth, atol=1e-9)
    det = FalseDetections(frame, xy, np.full(len(frame), 0.4), motions, first, first + n_frames)
    track, xy_world, summary = scene_tracks(det)
    np.testing.assert_allclose(xy_world, truth, atol=1e-9)
    assert len(summary.length) == 4 and (summary.length == n_frames).all()
    assert summary.censored.all()  # all alive at the scene's last frame
    # Each track holds one object only: the static ones have speed 0, the moving one 5 m/s.
    assert len(np.unique(track[np.arange(len(track)) % 4 == 3])) == 1
    speeds = summary.speed[track[np.arange(4)]]
    np.testing.assert_allclose(speeds, [0, 0, 0, 5.0], atol=1e-6)


def test_world_from_motions_matches_the_sequences_own_transform() -> None:
    root = default_root()
    info = SequenceInfo(0, np.arange(0, 40), read_calibration(root / "training" / "calib" / "0000.txt"),
                        load_ego_poses(root, 0))
    first = 5
    motions = np.stack([info.bev_motion(k - 1, k) for k in range(first + 1, 40)])
    world = world_from_motions(motions)
    for k in (first, first + 10, 39):
        np.testing.assert_allclose(world[k - first], info.bev_motion(k, first), atol=1e-6)


def test_linking_respects_the_gate_and_consecutive_frames() -> None:
    frame = np.array([0, 1, 2, 4, 5, 5])
    xy = np.array([[0, 0], [1.5, 0], [4.0, 0], [4.0, 0], [4.1, 0], [0, 0]], float)
    track = link(frame, xy, gate=2.0)
    assert track[0] == track[1]  # 1.5 m: linked
    assert track[2] != track[1]  # 2.5 m jump: a new track
    assert track[3] != track[2]  # frame 3 missing: a new track
    assert track[4] == track[3] and track[5] not in track[:5]


def test_survival_mle_accounts_for_censoring() -> None:
    # L = 3 still alive (2 continuations, no end) and L = 1 ended: ŝ = 2 / (2 + 1).
    assert survival_mle(np.array([3, 1]), np.array([True, False])) == pytest.approx(2 / 3)
    assert survival_mle(np.array([3, 1]), np.array([False, False])) == pytest.approx(2 / 4)
    # Geometric lengths (s = 0.8) starting anywhere in a 30-frame window, cut at its end.
    rng = np.random.default_rng(7)
    s, window = 0.8, 30
    start = rng.integers(0, window, 20000)
    length = rng.geometric(1 - s, len(start))
    observed = np.minimum(length, window - start)
    censored = start + length > window
    assert censored.mean() > 0.1
    assert survival_mle(observed, censored) == pytest.approx(s, abs=0.01)
    assert survival_mle(observed, np.zeros(len(observed), bool)) < s - 0.02  # ignoring censoring biases it down
    weights = np.ones((2, len(observed)))
    np.testing.assert_allclose(survival_mle(observed, censored, weights), survival_mle(observed, censored))


def test_auc_of_separating_scores() -> None:
    assert auc(np.array([0.9, 0.8]), np.array([0.1, 0.2])) == 1.0
    assert auc(np.array([0.1]), np.array([0.9])) == 0.0
    assert auc(np.array([0.5, 0.5]), np.array([0.5])) == 0.5


def test_multi_batch_outputs_are_stacked_with_their_probabilities() -> None:
    def batch(n: int, p: float, sensor: str) -> Detections:
        bev = np.column_stack([np.arange(n) + 10.0, np.tile([0, 0, 2, 1], (n, 1))])
        return Detections(0, Boxes(bev), np.zeros(n), np.full(n, p), np.zeros((n, 5, 5)), sensor)

    boxes, prob, index = stack_batches([batch(2, 0.3, "laser0"), batch(0, 0.0, "laser1"), batch(1, 0.9, "laser2")])
    assert len(boxes) == 3 and prob.tolist() == [0.3, 0.3, 0.9] and index.tolist() == [0, 0, 2]
    assert len(stack_batches([])[0]) == 0


# --- outputs --------------------------------------------------------------------------------------


def test_fitted_yaml_round_trip_and_clipping(tmp_path: Path) -> None:
    fitted = {"detectability_timestep_ratio": 0.25, "detectability_steady_state": 0.9999, "false_survival": 0.3}
    source = {"detector": "pointrcnn", "scenes_spec": "paper", "n_frames": 10, "ci95": {"false_survival": [0.2, 0.4]},
              "raw": {"detectability_steady_state": 1.2}}
    path = tmp_path / "fitted.yaml"
    write_fitted(path, fitted, source)
    text = path.read_text()
    assert text.startswith("# PDFMHT constants") and "clipped" in text
    data = yaml.safe_load(text)
    assert set(data) == {*FITTED_RANGES, "source"}
    assert data["source"]["ci95"]["false_survival"] == [0.2, 0.4]
    assert load_fitted(path) == fitted
    path.write_text(text.replace("false_survival: 0.3", "false_survival: 1.5"))
    with pytest.raises(ValueError, match="false_survival"):
        load_fitted(path)


def test_analyse_persistence_writes_every_output(tmp_path: Path) -> None:
    root = default_root()
    settings = RunSettings(detector={"name": "pointrcnn", "path": str(root / "detections" / "pointrcnn")},
                           tracker={"name": "none"}, dataset_root=root, scenes=["4:0-50"], eval=EvalParams(),
                           output_dir=tmp_path, progress=False, seed=3)
    stats = analyse_persistence(settings, tmp_path / "out", n_bootstrap=50, n_permutations=50)
    for name in ("stats.json", "fitted.yaml", "summary.md", "persistence.png"):
        assert (tmp_path / "out" / name).stat().st_size > 0
    written = json.loads((tmp_path / "out" / "stats.json").read_text(), parse_constant=pytest.fail)
    assert written["misses"]["n_obs"] == stats["misses"]["n_obs"] > 0
    assert written["misses"]["n_obs"] == written["misses"]["n_pairs"] + written["misses"]["n_segments"]
    fitted = load_fitted(tmp_path / "out" / "fitted.yaml")
    assert fitted["detectability_steady_state"] == pytest.approx(
        float(np.clip(stats["misses"]["d_star"], *FITTED_RANGES["detectability_steady_state"])))
    assert "Are misses more persistent" in (tmp_path / "out" / "summary.md").read_text()
    # Seeded: the same settings give the same numbers.
    again = analyse_persistence(settings, tmp_path / "again", n_bootstrap=50, n_permutations=50)
    assert again["misses"]["ci95"] == stats["misses"]["ci95"]


def test_a_scene_without_scored_cars_gives_nan_statistics_not_a_crash(tmp_path: Path) -> None:
    root = default_root()
    settings = RunSettings(detector={"name": "pointrcnn", "path": str(root / "detections" / "pointrcnn")},
                           tracker={"name": "none"}, dataset_root=root, scenes=["0:0-40"], eval=EvalParams(),
                           output_dir=tmp_path, progress=False)
    stats = analyse_persistence(settings, tmp_path / "out", n_bootstrap=20, n_permutations=20)
    assert stats["misses"]["n_objects"] == 0 and np.isnan(stats["misses"]["p11"])
    assert json.loads((tmp_path / "out" / "stats.json").read_text())["misses"]["p11"] is None
    fitted = load_fitted(tmp_path / "out" / "fitted.yaml")
    assert fitted["detectability_timestep_ratio"] == 0.75 and fitted["detectability_steady_state"] == 0.99
    assert stats["fitted"]["fallback"] == ["detectability_timestep_ratio", "detectability_steady_state"]
