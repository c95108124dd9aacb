"""Track-before-detect: VoxelJones processes only the tiles the tracker asks for, plus free empty tiles."""

from __future__ import annotations

import numpy as np
import pytest

from framework.kitti.calib import read_calibration
from framework.kitti.layout import default_root
from framework.lidar.simulator import SimulatorParams, simulate_tracking_frame
from framework.plugins import build_registry
from framework.types import FrameInputs


@pytest.fixture(scope="module")
def sweep() -> tuple[FrameInputs, object]:
    root = default_root()
    points = simulate_tracking_frame(root, 0, 20, SimulatorParams())
    return FrameInputs(20, np.eye(4), np.zeros((0, 4, 4)), points, True), read_calibration(root / "training" /
                                                                                           "calib" / "0000.txt")


def build(subselect: float, calibration: object) -> object:
    detector = build_registry().get("detector", "voxeljones").build({"subselect": subselect})
    detector.set_calibration(calibration)
    return detector


def test_subselect_chooses_the_top_priority_tiles_plus_empty_ones(sweep: tuple) -> None:
    inputs, calibration = sweep
    detector = build(1 / 3, calibration)
    priorities = np.zeros((20, 32))
    priorities[10, 16] = 5.0  # one tile the tracker wants detected
    mask = detector.select_tiles(inputs, priorities)
    empty = detector._prepared[3]
    assert mask[10, 16]
    assert np.array_equal(mask & ~empty & detector.check_tiles, np.zeros_like(mask) | (~empty & (priorities > 0)))
    assert not mask[~detector.check_tiles].any()


def test_subselected_detection_processes_fewer_tiles_and_is_a_subset(sweep: tuple) -> None:
    inputs, calibration = sweep
    full = build(0.0, calibration)
    every = full.detect(inputs)
    sub = build(1 / 3, calibration)
    priorities = np.random.default_rng(0).random((20, 32))
    mask = sub.select_tiles(inputs, priorities)
    part = sub.detect(FrameInputs(inputs.frame, inputs.ego_from_previous, inputs.future_ego, inputs.lidar, True,
                                  tile_mask=mask))
    assert sub.tiles_processed <= round(full.check_tiles.sum() / 3)
    assert sub.tiles_processed < full.tiles_processed
    assert np.all(mask[part.extras["tile"][:, 0], part.extras["tile"][:, 1]])
    assert len(part) <= len(every)


def test_subselect_off_selects_nothing(sweep: tuple) -> None:
    inputs, calibration = sweep
    assert build(0.0, calibration).select_tiles(inputs, np.ones((20, 32))) is None
