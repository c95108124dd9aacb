"""VoxelJones boxes land in the labels' (rectified) frame on real tracking sweeps: the R0_rect convention.

Why this test: KITTI labels are in the rectified camera frame, and R0_rect turns the BEV plane by
δ = 7.45 mrad on 2011_09_26 (scene 0). BT630 was trained by its authors on points built without
R0_rect against the rectified labels, so it must be fed unrectified points; fed rectified ones, its
boxes come out turned by ≈ δ, i.e. each lands ≈ δ·r counter-clockwise of its car (r its range). The
full evidence (154 sweeps, bootstrap errors, controls) is in
:func:`plugins.detectors.voxeljones.detector.to_label_frame`.
"""

from __future__ import annotations

import numpy as np
import pytest

from framework.plugins import build_registry
from framework.types import FrameInputs
from plugins.detectors.voxeljones.convention_study import (
    Frame,
    lateral_longitudinal,
    matches,
    r0_yaw,
    tracking_frames,
)

#: Every 10th real sweep of scene 0 (16 sweeps, ~25 matched cars). Five sweeps are too few: the lateral
#: residual of one match scatters by ~0.13 m (per car by ~0.1 m), the size of the effect itself (δ·r ≈
#: 0.14 m at r ≈ 19 m), and among evenly spaced 5-sweep sets some fail to separate the conventions
#: (frames 25, 55, ..., 145: +0.060 m with rectified points against a bound of 0.062 m); every 10th sweep
#: separates them at each of the five offsets tried (right convention |lat| ≤ 0.059 m, wrong ≥ 0.105 m,
#: bounds 0.068-0.073 m).
FRAMES = range(0, 154, 10)


@pytest.fixture(scope="module")
def frames() -> list[Frame]:
    return tracking_frames(frames=FRAMES)


def _lateral(frames: list[Frame], params: dict) -> tuple[float, float, int]:
    """(mean lateral residual [m], mean range [m], matches) of the Car matches of a detector built with ``params``."""
    detector = build_registry().get("detector", "voxeljones").build(params)
    dets = []
    for fr in frames:
        detector.set_calibration(fr.calibration)
        d = detector.detect(FrameInputs(fr.gt.frame, np.eye(4), np.zeros((0, 4, 4)), fr.lidar))
        dets.append({"bev": d.boxes.bev, "score": d.score, "window": d.extras["window"], "tile": d.extras["tile"]})
    m = matches(frames, dets)
    r, lateral, _ = lateral_longitudinal(m["label"], m["det"])
    return float(lateral.mean()), float(r.mean()), len(r)


def test_bt630_boxes_sit_on_the_labels_not_turned_by_r0_rect(frames: list[Frame]) -> None:
    assert len(frames) == 16
    delta = r0_yaw(frames[0].calibration)
    assert delta == pytest.approx(7.445e-3, abs=1e-5)
    lateral, mean_range, n = _lateral(frames, {})
    wrong, _, _ = _lateral(frames, {"point_frame": "rectified"})
    # Bound: halfway between the right convention (0) and the wrong one, which moves every box by δ·r, so
    # the mean by δ·r̄ (0.14 m here). Measured: −0.003 m with the default (unrectified) points, +0.118 m
    # with rectified ones; a convention that turned the boxes by R0_rect once more would sit near +0.14 m.
    bound = delta * mean_range / 2
    assert n >= 20
    assert abs(lateral) < bound
    assert wrong > bound  # the test can tell the conventions apart on these sweeps
