"""The fused PDFMHT (camera + lasers, SPEC §5.3–5.6) on small synthetic scenes with known truth."""

from __future__ import annotations

import numpy as np
import pytest

from framework.errors import ConfigError, RecordError
from framework.types import Boxes, Detections, FrameInputs
from plugins.trackers.pdfmht.multisensor import beam_factor, ring_of
from plugins.trackers.pdfmht.params import PDFMHTParams
from plugins.trackers.pdfmht.tracker import PDFMHT

RING = 16  # −2.33° nominal: the beam is ~0.6 m above the road 18 m ahead, where the car drives
CLUTTER = np.array([15.0, -6.0])


def _radial_cov(xy: np.ndarray, along: float, across: float) -> np.ndarray:
    u = xy / np.linalg.norm(xy)
    rot = np.array([[u[0], -u[1]], [u[1], u[0]]])
    cov = np.diag([1.0, 1.0, 1.0, 0.09, 0.04])
    cov[:2, :2] = rot @ np.diag([along**2, across**2]) @ rot.T
    return cov


def _frames(n: int, bias: float, with_lasers: bool, seed: int = 0):
    """A car driving away at 5 m/s from (16, 2); the camera sees it ``bias`` times too far."""
    rng = np.random.default_rng(seed)
    for f in range(n):
        truth = np.array([16.0 + 0.5 * f, 2.0])
        seen = truth * bias + rng.normal(0, [0.3, 0.05])
        cam = Detections(f, Boxes(np.array([[seen[0], seen[1], 0.0, 2.0, 0.85]])), np.array([0.9]), np.array([0.9]),
                         _radial_cov(seen, 2.0, 0.3)[None], "camera")
        batches = [cam]
        if with_lasers:
            box = np.array([[*(truth + rng.normal(0, 0.1, 2)), 0.0, 2.0, 0.85],
                            [*CLUTTER, 0.3, 2.0, 0.85]])  # a static non-vehicle segment every frame
            cov = np.tile(np.diag([0.04, 0.04, 0.05, 0.09, 0.04]), (2, 1, 1))
            for ring in (1, 6, 11, RING, 21, 26):
                rows = slice(0, 2) if ring == RING else slice(0, 0)
                batches.append(Detections(f, Boxes(box[rows]), np.full(2, 0.5)[rows], np.full(2, 0.5)[rows],
                                          cov[rows], f"laser{ring}", {"fragment": np.zeros(2, bool)[rows]}))
        yield FrameInputs(f, np.eye(4), np.zeros((0, 4, 4))), batches, truth


def _run(n: int, bias: float, with_lasers: bool, **params):
    tracker = PDFMHT(PDFMHTParams(**params))
    tracker.start_sequence(None)
    out = []
    for inputs, batches, truth in _frames(n, bias, with_lasers):
        out.append((tracker.step(inputs, batches), truth))
    return tracker, out


def test_lasers_correct_the_camera_range_bias_and_learn_it() -> None:
    tracker, out = _run(40, 1.1, True)
    est, truth = out[-1]
    assert len(est.track_id) == 1, "one car, and the repeated clutter segment is never tracked"
    assert np.linalg.norm(est.boxes.bev[0, :2] - truth) < 0.5
    slot = np.flatnonzero(tracker.slots.alive & (tracker.slots.reported_score > 0.1))[0]
    assert tracker.slots.bias[slot] == pytest.approx(1.1, abs=0.03)
    grid = tracker.fusion.laser_grid
    clutter, empty = grid.occupancy_at(np.array([CLUTTER, [30.0, -6.0]]))
    # fixed point of o ← (0.9·o + 0.5)·0.5 ≈ 0.45 with a return every frame, against the 0.05 floor
    assert clutter > 0.4 > 0.1 > empty


def test_camera_alone_keeps_the_range_bias() -> None:
    _, out = _run(40, 1.1, False)
    est, truth = out[-1]
    assert len(est.track_id) == 1
    assert est.boxes.bev[0, 0] - truth[0] > 0.08 * truth[0]  # still ~10 % too far: nothing to correct it


def test_lidar_only_objects_are_never_tracked() -> None:
    tracker = PDFMHT(PDFMHTParams())
    for inputs, batches, _ in _frames(20, 1.0, True):
        est = tracker.step(inputs, [b for b in batches if b.sensor != "camera"])
        assert len(est.track_id) == 0
    assert not tracker.slots.alive.any()


def test_without_genuity_the_laser_grid_remembers_nothing() -> None:
    tracker, _ = _run(20, 1.0, True, genuity=False)
    assert tracker.fusion.laser_grid.occupancy_at(CLUTTER[None])[0] == pytest.approx(0.05)


def test_beam_factor_and_ring_names() -> None:
    assert ring_of("laser26") == 26
    with pytest.raises(RecordError, match="laser<ring>"):
        ring_of("laserX")
    ranges = np.array([8.0, 18.0, 60.0])
    f = beam_factor(ranges, 26, 1.73, [0.2, 1.1, 1.5, 2.0], [1.0, 0.7, 0.3, 0.1])
    np.testing.assert_allclose(f, [1.0, 0.1, 0.1])  # −6.8°: the beam reaches the road ~14.5 m ahead
    f = beam_factor(ranges, 1, 1.73, [0.2, 1.1, 1.5, 2.0], [1.0, 0.7, 0.3, 0.1])
    np.testing.assert_allclose(f, [0.3, 0.1, 0.1])  # +1.5°: 1.94 m up at 8 m, over the roofs beyond


def test_fusion_refuses_mht_and_needs_fragment_flags() -> None:
    inputs, batches, _ = next(_frames(1, 1.0, True))
    with pytest.raises(ConfigError, match="hypotheses=1"):
        PDFMHT(PDFMHTParams(hypotheses=3)).step(inputs, batches)
    bad = Detections(0, batches[RING // 5 + 1].boxes, np.full(2, 0.5), np.full(2, 0.5),
                     batches[RING // 5 + 1].covariance, "laser16")
    with pytest.raises(RecordError, match="fragment"):
        PDFMHT(PDFMHTParams()).step(inputs, [batches[0], bad])
