"""Every tracker survives hostile frames without an error or a NaN in any output (issue 9 §2).

Each case is a short synthetic sequence fed through ``start_sequence`` / ``step`` exactly as the
runner does, including the 1-second prediction (``future_ego``), so the prediction path is covered.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from framework.kitti.calib import read_calibration
from framework.kitti.layout import default_root
from framework.plugins import build_registry
from framework.types import Boxes, Detections, FrameInputs, SequenceInfo, TrackEstimates

TRACKERS = {
    "pdfmht": {},
    "pdfmht-mht": {"hypotheses": 3},
    "pdfmht-no-genuity": {"genuity": False, "detectability": False},
    "ab3dmot-2019": {"preset": "2019"},
    "ab3dmot-2022": {"preset": "2022"},
    "none": {},
}
REGISTRY = build_registry()
CALIBRATION = read_calibration(default_root() / "training" / "calib" / "0000.txt")
NOISE = np.diag([0.16, 0.16, 0.04, 0.25, 0.0625])


def _tracker(key: str):
    name = key.split("-")[0]
    return REGISTRY.get("tracker", name).build(dict(TRACKERS[key]))


def _detections(frame: int, bev: np.ndarray, score: float | np.ndarray = 0.9) -> Detections:
    bev = np.asarray(bev, np.float64).reshape(-1, 5)
    n = len(bev)
    score = np.broadcast_to(np.asarray(score, np.float64), (n,)).copy()
    return Detections(frame, Boxes(bev, np.full(n, -0.8), np.full(n, 0.8)), score + 3.0, score,
                      np.broadcast_to(NOISE, (n, 5, 5)).copy(), "pointrcnn")


def _translation(dx: float) -> np.ndarray:
    t = np.eye(4)
    t[0, 3] = -dx  # the ego moved dx forward: the world moves back in its frame
    return t


def _run(key: str, frames: list[list[Detections]], ego: list[np.ndarray] | None = None) -> list[TrackEstimates]:
    tracker = _tracker(key)
    n = len(frames)
    ego = ego or [np.eye(4)] * n
    poses = np.tile(np.eye(4), (n + 10, 1, 1))
    tracker.start_sequence(SequenceInfo(0, np.arange(n), CALIBRATION, poses))
    out = []
    for f, batches in enumerate(frames):
        future = np.stack([ego[min(f + k, n - 1)] for k in range(1, 11)])
        out.append(tracker.step(FrameInputs(f, ego[f] if f else np.eye(4), future, horizon=10), batches))
    return out


def _assert_finite(estimates: list[TrackEstimates]) -> None:
    for est in estimates:
        assert np.isfinite(est.boxes.bev).all(), f"frame {est.frame}: NaN or inf in boxes"
        assert np.isfinite(est.score).all(), f"frame {est.frame}: NaN or inf in scores"
        for horizon, boxes in est.predicted.items():
            assert np.isfinite(boxes.bev).all(), f"frame {est.frame}: NaN in the {horizon}-frame prediction"


def _car(frame: int, x0: float = 15.0, y: float = 1.0) -> np.ndarray:
    return np.array([x0 + 0.5 * frame, y, 0.0, 2.0, 0.9])


@pytest.mark.parametrize("key", TRACKERS)
def test_frames_without_detections(key: str) -> None:
    frames = [[_detections(f, _car(f))] if f % 3 == 0 else [_detections(f, np.zeros((0, 5)))] for f in range(12)]
    frames += [[] for _ in range(3)]  # no batch at all
    _assert_finite(_run(key, frames))


@pytest.mark.parametrize("key", TRACKERS)
def test_hundreds_of_detections(key: str) -> None:
    rng = np.random.default_rng(0)
    frames = []
    for f in range(4):
        n = 400
        bev = np.column_stack([rng.uniform(2, 55, n), rng.uniform(-30, 30, n), rng.uniform(-math.pi, math.pi, n),
                               np.full(n, 2.0), np.full(n, 0.9)])
        frames.append([_detections(f, bev, rng.uniform(0.05, 0.99, n))])
    _assert_finite(_run(key, frames))


@pytest.mark.parametrize("key", TRACKERS)
def test_duplicate_detections(key: str) -> None:
    """Six identical boxes per frame. Every tracker here assumes one detection per object (no NMS of
    its own), so six copies become six tracks; what must hold is that nothing breaks numerically
    (identical boxes make singular-looking cost ties and zero-distance pairs)."""
    frames = [[_detections(f, np.tile(_car(f), (6, 1)))] for f in range(8)]
    out = _run(key, frames)
    _assert_finite(out)
    assert len(set(out[-1].track_id.tolist())) == len(out[-1].track_id)  # labels stay unique


@pytest.mark.parametrize("key", TRACKERS)
def test_detections_far_outside_the_region(key: str) -> None:
    far = np.array([[1e4, 0, 0, 2, 0.9], [-500, 3e3, 1, 2, 0.9], [30, -1e5, 0, 2, 0.9], [0.0, 0.0, 0.0, 2.0, 0.9]])
    frames = [[_detections(f, np.vstack([far, _car(f)]))] for f in range(6)]
    _assert_finite(_run(key, frames))


@pytest.mark.parametrize("key", TRACKERS)
def test_sudden_ego_jump(key: str) -> None:
    """A missing pose in the middle of a drive: one frame's ego motion is 40 m and 90 degrees."""
    jump = _translation(40.0)
    c, s = math.cos(math.pi / 2), math.sin(math.pi / 2)
    jump[:2, :2] = [[c, -s], [s, c]]
    ego = [_translation(0.5)] * 5 + [jump] + [_translation(0.5)] * 5
    frames = [[_detections(f, _car(0, 15.0 if f < 5 else -20.0))] for f in range(11)]
    _assert_finite(_run(key, frames, ego))


@pytest.mark.parametrize("key", TRACKERS)
def test_a_scene_of_one_frame(key: str) -> None:
    out = _run(key, [[_detections(0, _car(0))]])
    assert len(out) == 1
    _assert_finite(out)
    out = _run(key, [[_detections(0, np.zeros((0, 5)))]])
    _assert_finite(out)
