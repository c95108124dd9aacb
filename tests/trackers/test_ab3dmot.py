"""Tests of the ``ab3dmot`` and ``none`` trackers on hand-built sequences.

Each test builds synthetic PointRCNN-like detections (3-D boxes, identity covariance) frame by
frame and checks one rule of SPEC §3: the lifecycle (min_hits, max_age, the frame_count rule),
identity keeping, orientation correction, presets, ego motion and the 1-second prediction.
"""

from __future__ import annotations

import numpy as np
import pytest

from framework.errors import ConfigError
from framework.types import Boxes, Detections, FrameInputs, TrackEstimates, wrap_angle
from plugins.trackers import ab3dmot, no_tracking
from plugins.trackers.ab3dmot import greedy_assignment, orientation_correction

HALF_LENGTH, HALF_WIDTH, HALF_HEIGHT, Z_CENTRE = 1.95, 0.8, 0.75, -0.9  # a car on ground at z = -1.65
IDENTITY_FUTURE = np.tile(np.eye(4), (10, 1, 1))


def sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-np.asarray(x, dtype=float)))


def detections(frame: int, rows: list[tuple[float, float, float]], score: float = 5.0,
               with_height: bool = True) -> Detections:
    """Cars at ``(x, y, heading)`` rows."""
    n = len(rows)
    bev = np.array([[x, y, h, HALF_LENGTH, HALF_WIDTH] for x, y, h in rows]).reshape(n, 5)
    boxes = Boxes(bev, np.full(n, Z_CENTRE), np.full(n, HALF_HEIGHT)) if with_height else Boxes(bev)
    scores = np.full(n, score)
    return Detections(frame, boxes, scores, sigmoid(scores), np.tile(np.eye(5), (n, 1, 1)), "pointrcnn")


def frame_inputs(frame: int, ego: np.ndarray | None = None, future: np.ndarray | None = None) -> FrameInputs:
    return FrameInputs(frame, np.eye(4) if ego is None else ego, IDENTITY_FUTURE if future is None else future,
                       horizon=10)


def build(kind: str = "ab3dmot", **values: object):
    spec = (ab3dmot if kind == "ab3dmot" else no_tracking).persistbench_trackers()[0]
    assert spec.name == kind
    return spec.build(dict(values))


def run(tracker, frames: list[list[tuple[float, float, float]]]) -> list[TrackEstimates]:
    tracker.start_sequence(None)
    return [tracker.step(frame_inputs(k), [detections(k, rows)]) for k, rows in enumerate(frames)]


def ids(estimates: list[TrackEstimates]) -> list[list[int]]:
    return [sorted(e.track_id.tolist()) for e in estimates]


# --------------------------------------------------------------------------------- lifecycle
def test_single_car_is_reported_in_the_first_frames_by_the_frame_count_rule() -> None:
    # frame_count <= min_hits reports every track of the first 3 frames; after that hits >= 3 holds.
    out = run(build(preset="2019"), [[(10.0 + 0.5 * k, 2.0, 0.0)] for k in range(5)])
    assert ids(out) == [[1]] * 5
    np.testing.assert_allclose(out[0].boxes.bev[0], [10.0, 2.0, 0.0, HALF_LENGTH, HALF_WIDTH])
    np.testing.assert_allclose(out[0].boxes.z, [Z_CENTRE])
    np.testing.assert_allclose(out[0].boxes.half_height, [HALF_HEIGHT])
    np.testing.assert_allclose(out[0].score, sigmoid([5.0]))


def test_car_appearing_later_needs_min_hits() -> None:
    frames = [[] for _ in range(5)] + [[(10.0 + 0.5 * k, 2.0, 0.0)] for k in range(5)]
    out = run(build(preset="2019"), frames)
    assert ids(out) == [[]] * 7 + [[1]] * 3  # third hit at frame index 7


def test_one_frame_miss_keeps_id_and_reports_prediction() -> None:
    truth = [(10.0 + 1.0 * k, 2.0, 0.0) for k in range(9)]
    frames = [[t] for t in truth]
    frames[6] = []
    out = run(build(preset="2019"), frames)
    assert ids(out) == [[1]] * 9
    # The missed frame reports the predicted box: last estimate advanced by the velocity estimate.
    assert abs(out[6].boxes.bev[0, 0] - truth[6][0]) < 0.3
    assert abs(out[6].boxes.bev[0, 0] - out[5].boxes.bev[0, 0]) > 0.7


def test_two_frame_miss_deletes_and_next_detection_gets_new_id() -> None:
    truth = [(10.0 + 1.0 * k, 2.0, 0.0) for k in range(11)]
    frames = [[t] for t in truth]
    frames[6] = frames[7] = []
    out = run(build(preset="2019"), frames)
    # frame 6: predicted box of id 1; frame 7: deleted; frames 8, 9: new track below min_hits.
    assert ids(out) == [[1]] * 7 + [[], [], [], [2]]


def test_two_crossing_cars_keep_their_ids() -> None:
    a = [(10.0 + 0.8 * k, -6.0 + 0.8 * k, np.pi / 4) for k in range(16)]
    b = [(10.0 + 0.8 * k, 6.0 - 0.8 * k, -np.pi / 4) for k in range(16)]
    out = run(build(preset="2019"), [[ra, rb] for ra, rb in zip(a, b, strict=True)])
    for k, e in enumerate(out):
        assert len(e) == 2
        id_of_a = e.track_id[np.argmin(np.hypot(*(e.boxes.bev[:, :2] - a[k][:2]).T))]
        assert id_of_a == 1, f"frame {k}: car A reported under id {id_of_a}"


def test_flipped_heading_is_corrected() -> None:
    frames = [[(10.0 + 0.5 * k, 2.0, 0.0)] for k in range(8)]
    frames[5] = [(12.5, 2.0, np.pi)]  # the detector reports the car facing backwards
    out = run(build(preset="2019"), frames)
    assert ids(out) == [[1]] * 8
    # The track follows the detection's heading by π, so its box is the same rectangle, not one
    # rotated half-way (an uncorrected update would give about 0.62 π).
    assert abs(wrap_angle(out[5].boxes.bev[0, 2] - np.pi)) < 0.05
    assert abs(np.sin(out[5].boxes.bev[0, 2])) < 0.05
    assert abs(np.sin(out[7].boxes.bev[0, 2])) < 0.05


def test_orientation_correction_rules() -> None:
    trk = np.array([0.0, 0.0, np.pi - 0.05, -np.pi + 0.05, 0.3])
    det = np.array([np.pi, 2.0, -np.pi + 0.05, np.pi - 0.05, 0.1])
    out = orientation_correction(trk, det)
    assert abs(wrap_angle(out[0] - np.pi)) < 1e-12            # flipped by π
    assert abs(wrap_angle(out[1] - np.pi)) < 1e-12            # 2.0 rad apart > 90°: flipped
    np.testing.assert_allclose(det[2:] - out[2:], [0.1, -0.1, -0.2], atol=1e-12)  # straddling ±π: 2π shift
    assert np.all(np.abs(wrap_angle(det) - out) <= np.pi / 2 + 1e-12)


def test_empty_frames() -> None:
    tracker = build(preset="2019")
    tracker.start_sequence(None)
    first = tracker.step(frame_inputs(0), [])
    assert len(first) == 0 and len(first.predicted[10]) == 0
    assert len(tracker.step(frame_inputs(1), [Detections.empty(1, "pointrcnn")])) == 0  # BEV-only but empty
    # Frame 2 is still within the first min_hits frames (reported); at frame 3 the track has 2 hits
    # and frame_count 4 (not reported); at frame 4 it has 3 hits. Faithful to the authors' rule.
    reported = [ids([tracker.step(frame_inputs(k), [detections(k, [(10.0, 0.0, 0.0)])])])[0] for k in (2, 3, 4)]
    assert reported == [[1], [], [1]]
    assert ids([tracker.step(frame_inputs(5), [detections(5, [])])]) == [[1]]  # missed once
    assert ids([tracker.step(frame_inputs(6), [])]) == [[]]  # missed twice: deleted


def test_several_batches_are_concatenated() -> None:
    tracker = build(preset="2019")
    out = tracker.step(frame_inputs(0), [detections(0, [(10.0, 0.0, 0.0)]), detections(0, [(20.0, 5.0, 0.0)])])
    assert ids([out]) == [[1, 2]]


def test_ids_restart_in_each_sequence() -> None:
    tracker = build(preset="2019")
    run(tracker, [[(10.0, 0.0, 0.0), (20.0, 0.0, 0.0)]] * 2)
    assert ids(run(tracker, [[(10.0, 0.0, 0.0)]])) == [[1]]


def test_kalman_filter_matches_a_textbook_filter_per_track() -> None:
    """The batched filter equals an unbatched one with the SPEC matrices, for each of two tracks."""
    rng = np.random.default_rng(3)
    tracks = [np.array([10.0, 2.0, 0.1]), np.array([25.0, -6.0, -0.2])]
    vel = [np.array([0.9, 0.1]), np.array([-0.5, 0.4])]
    frames = [[(*(t[:2] + k * v + rng.normal(0, 0.1, 2)), t[2] + rng.normal(0, 0.02)) for t, v in
               zip(tracks, vel, strict=True)] for k in range(8)]
    out = run(build(preset="2019"), frames)

    F = np.eye(10)
    F[0, 7] = F[1, 8] = F[2, 9] = 1
    H = np.eye(7, 10)
    Q = np.diag([1.0] * 7 + [0.01] * 3)
    for j in range(2):
        z_of = [np.array([r[j][0], r[j][1], Z_CENTRE - HALF_HEIGHT, r[j][2], 2 * HALF_LENGTH, 2 * HALF_WIDTH,
                          2 * HALF_HEIGHT]) for r in frames]
        x = np.concatenate([z_of[0], np.zeros(3)])
        P = np.diag([10.0] * 7 + [10000.0] * 3)
        for k in range(1, 8):
            x, P = F @ x, F @ P @ F.T + Q
            S = H @ P @ H.T + np.eye(7)
            K = P @ H.T @ np.linalg.inv(S)
            x = x + K @ (z_of[k] - H @ x)
            P = (np.eye(10) - K @ H) @ P
            row = out[k].boxes.bev[out[k].track_id == j + 1][0]
            np.testing.assert_allclose(row[[0, 1, 2]], x[[0, 1, 3]], atol=1e-9)
            np.testing.assert_allclose(out[k].boxes.z[out[k].track_id == j + 1], [x[2] + x[6] / 2], atol=1e-9)


# ----------------------------------------------------------------------------------- presets
def test_2019_preset_values() -> None:
    s = build(preset="2019").settings
    assert (s.metric, s.algorithm, s.threshold, s.min_hits, s.max_age, s.ego_compensation) == (
        "iou_3d", "hungarian", 0.1, 3, 2, False)


def test_2022_preset_uses_giou_with_negative_threshold() -> None:
    s = build(preset="2022").settings
    assert (s.metric, s.algorithm, s.threshold, s.min_hits, s.max_age, s.ego_compensation) == (
        "giou_3d", "hungarian", -0.2, 3, 2, True)
    # A detection 4.5 m away from a parked car's track does not overlap it (IoU 0) but has GIoU of
    # about -0.07 > -0.2: 2022 keeps the id, 2019 starts a new (not yet reported) track.
    frames = [[(10.0, 2.0, 0.0)]] * 5 + [[(14.5, 2.0, 0.0)]] * 2
    assert ids(run(build(preset="2022"), frames))[6] == [1]
    assert ids(run(build(preset="2019"), frames))[6] == []


def test_overrides_keep_the_rest_of_the_preset() -> None:
    s = build(preset="2022", threshold=-0.4, algorithm="greedy").settings
    assert (s.metric, s.algorithm, s.threshold, s.ego_compensation) == ("giou_3d", "greedy", -0.4, True)


def test_unknown_preset_and_bad_values_fail_with_config_error() -> None:
    with pytest.raises(ConfigError, match=r"unknown preset '2020'.*2019, 2022"):
        build(preset="2020")
    with pytest.raises(ConfigError, match="unknown metric"):
        build(metric="iou_2d")
    with pytest.raises(ConfigError, match="unknown algorithm"):
        build(algorithm="murty")
    with pytest.raises(ConfigError, match="max_age"):
        build(max_age=0)
    with pytest.raises(ConfigError, match="unknown config key"):
        build(gating=3)


def test_bev_only_detections_are_refused() -> None:
    tracker = build(preset="2019")
    with pytest.raises(ConfigError, match="iou_3d needs 3-D boxes; detector pointrcnn gives BEV only"):
        tracker.step(frame_inputs(0), [detections(0, [(10.0, 0.0, 0.0)], with_height=False)])


def test_dist_3d_threshold_is_a_distance() -> None:
    frames = [[(10.0, 2.0, 0.0)]] * 4 + [[(11.5, 2.0, 0.0)]]
    assert ids(run(build(metric="dist_3d", threshold=2.0), frames))[4] == [1]
    far = [[(10.0, 2.0, 0.0)]] * 4 + [[(12.5, 2.0, 0.0)]]
    out = run(build(metric="dist_3d", threshold=2.0), far)
    assert ids(out)[4] == [1] and out[4].boxes.bev[0, 0] == pytest.approx(10.0, abs=0.2)  # missed, predicted


def test_greedy_differs_from_hungarian() -> None:
    affinity = np.array([[0.9, 0.8], [0.7, 0.0]])
    rows, cols = greedy_assignment(affinity, 0.1)
    assert list(zip(rows.tolist(), cols.tolist(), strict=True)) == [(0, 0)]  # (1, 1) is below threshold
    # Greedy tracker on the same data still works end to end.
    assert ids(run(build(algorithm="greedy"), [[(10.0, 0.0, 0.0), (14.0, 0.0, 0.0)]] * 5))[4] == [1, 2]


# -------------------------------------------------------------------------- ego and prediction
def ego_step(forward: float, yaw: float) -> np.ndarray:
    """BEV transform previous → current frame when the ego car moves ``forward`` and turns by ``yaw``."""
    pose = np.eye(4)
    pose[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
    pose[0, 3] = forward
    return np.linalg.inv(pose)


def predict_static_object(preset: str, yaw: float, frames: int) -> tuple[float, float]:
    """Position and heading error of the 1 s prediction of a parked car seen from a moving ego car."""
    step = ego_step(1.0, yaw)  # 10 m/s
    future = np.tile(step, (10, 1, 1))
    tracker = build(preset=preset)
    tracker.start_sequence(None)
    world = np.array([25.0, 4.0, Z_CENTRE, 1.0])  # in frame 0
    heading = 0.3
    for k in range(frames):
        point = np.linalg.matrix_power(step, k) @ world
        det = detections(k, [(point[0], point[1], heading - yaw * k)])
        out = tracker.step(FrameInputs(k, step if k else np.eye(4), future, horizon=10), [det])
    assert ids([out]) == [[1]]
    expected = np.linalg.matrix_power(step, frames - 1 + 10) @ world  # the static car 10 frames later
    predicted = out.predicted[10]
    assert predicted.z[0] == pytest.approx(Z_CENTRE, abs=0.1)
    return (float(np.hypot(*(predicted.bev[0, :2] - expected[:2]))),
            float(abs(wrap_angle(predicted.bev[0, 2] - (heading - yaw * (frames - 1 + 10))))))


@pytest.mark.parametrize("preset", ["2019", "2022"])
@pytest.mark.parametrize("yaw", [0.0, 0.01])
def test_static_object_seen_from_moving_ego_is_predicted_in_place(preset: str, yaw: float) -> None:
    # Without ego compensation (2019) the filter's velocity is relative to the ego car; the
    # prediction must remove that part or the true future ego motion would count it twice.
    position_error, heading_error = predict_static_object(preset, yaw, 8)
    assert position_error < 0.5
    assert heading_error < 0.05


def test_2019_velocity_lags_in_sustained_turns_but_2022_does_not() -> None:
    # Seen from a turning ego car, a parked car's ego-frame velocity rotates every frame; the 2019
    # constant-velocity filter lags behind it, and the lag grows while the turn lasts (0.2 rad/s).
    # That is the 2019 tracker's own limitation; the 2022 compensation removes it.
    assert predict_static_object("2019", 0.02, 15)[0] > 1.0
    assert predict_static_object("2022", 0.02, 15)[0] < 0.01


def test_moving_object_from_static_ego_is_extrapolated() -> None:
    out = run(build(preset="2019"), [[(10.0 + 1.0 * k, 2.0, 0.0)] for k in range(8)])
    assert out[-1].predicted[10].bev[0, 0] == pytest.approx(17.0 + 10.0, abs=0.5)


def test_no_prediction_near_the_end_of_the_sequence() -> None:
    tracker = build(preset="2019")
    out = tracker.step(FrameInputs(0, np.eye(4), np.tile(np.eye(4), (3, 1, 1)), horizon=10),
                       [detections(0, [(10, 0, 0)])])
    assert dict(out.predicted) == {}


def test_2022_compensates_ego_motion_for_association() -> None:
    # Ego drives 5 m/frame past a parked car: the car jumps 5 m per frame in the ego frame, more than
    # its length. 2022 moves its tracks with the ego car and keeps one id; 2019 cannot.
    step = ego_step(5.0, 0.0)
    world = np.array([40.0, 4.0, Z_CENTRE, 1.0])
    results = {}
    for preset in ("2019", "2022"):
        tracker = build(preset=preset)
        seen = []
        for k in range(6):
            p = np.linalg.matrix_power(step, k) @ world
            out = tracker.step(FrameInputs(k, step if k else np.eye(4), IDENTITY_FUTURE, horizon=10),
                               [detections(k, [(p[0], p[1], 0.0)])])
            seen.append(sorted(out.track_id.tolist()))
        results[preset] = seen
    assert results["2022"] == [[1]] * 6
    assert results["2019"][5] == []


# ----------------------------------------------------------------------------------- none
def test_none_gives_fresh_ids_every_frame() -> None:
    tracker = build("none")
    tracker.start_sequence(None)
    step = ego_step(1.0, 0.0)
    seen: list[int] = []
    for k in range(4):
        det = detections(k, [(10.0, 0.0, 0.1), (20.0, 3.0, 0.0)], score=-2.0)
        out = tracker.step(FrameInputs(k, np.eye(4), np.tile(step, (10, 1, 1)), horizon=10), [det])
        assert len(out) == 2
        np.testing.assert_allclose(out.score, sigmoid([-2.0, -2.0]))
        np.testing.assert_allclose(out.predicted[10].bev[:, :3], [[0.0, 0.0, 0.1], [10.0, 3.0, 0.0]], atol=1e-12)
        seen += out.track_id.tolist()
    assert seen == list(range(1, 9))
    assert len(tracker.step(frame_inputs(4), [])) == 0
    tracker.start_sequence(None)
    assert tracker.step(frame_inputs(0), [detections(0, [(5.0, 0.0, 0.0)])]).track_id.tolist() == [1]
