"""Records refuse inconsistent columns with a RecordError; readers turn it into an InputError naming the file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import framework.kitti.parsing as parsing
from framework.errors import InputError, PersistBenchError, RecordError
from framework.kitti.detections import read_sequence_csv
from framework.types import Boxes, Detections, TrackEstimates

LINE = ("0,2,298.3125,165.1800,458.2292,293.4391,8.2981,1.9605,1.8137,4.7549,-4.5720,1.8435,13.5308,"
        "-2.1125,-1.7867")


def _boxes(n: int) -> Boxes:
    bev = np.zeros((n, 5))
    bev[:, 3:5] = 1.0
    return Boxes(bev)


def test_a_record_with_nan_is_a_record_error_and_a_value_error() -> None:
    bev = np.ones((2, 5))
    bev[1, 0] = np.nan
    with pytest.raises(RecordError, match="NaN or infinity") as info:
        Boxes(bev)
    assert isinstance(info.value, ValueError) and isinstance(info.value, PersistBenchError)
    assert not isinstance(info.value, InputError)  # a record knows no file


def test_detections_and_estimates_refuse_inconsistent_columns() -> None:
    with pytest.raises(RecordError, match=r"probability must lie in \[0, 1\]"):
        Detections(0, _boxes(1), np.ones(1), np.full(1, 1.5), np.tile(np.eye(5), (1, 1, 1)))
    with pytest.raises(RecordError, match="frame 4: track ids are not unique"):
        TrackEstimates(4, np.array([7, 7]), _boxes(2), np.full(2, 0.5))


def test_a_detection_line_a_record_refuses_is_still_reported_at_its_file_and_line(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A record check the line checks do not repeat (here: forced on the second line) still names file:line."""
    real = parsing.camera_to_bev

    def second_box_inverted(hwl: np.ndarray, xyz: np.ndarray, rot_y: np.ndarray) -> Boxes:
        boxes = real(hwl, xyz, rot_y)
        bev = boxes.bev.copy()
        bev[np.isclose(xyz[:, 0], -1.0), 3] = -1.0  # the box at x = -1 gets a negative half length
        return Boxes(bev, boxes.z, boxes.half_height)

    monkeypatch.setattr(parsing, "camera_to_bev", second_box_inverted)
    path = tmp_path / "0000.txt"
    path.write_text(LINE + "\n" + LINE.replace("-4.5720", "-1.0") + "\n")
    with pytest.raises(InputError, match=r"0000\.txt:2: expected a box \(h, w, l, x, y, z, rot_y\): "
                                         r"box half sizes must be non-negative") as info:
        read_sequence_csv(path)
    assert info.value.path == path and info.value.line == 2


# --- trusted records: no copy, no check when built; checked once at the plugin boundary -------------------


def test_a_trusted_record_wraps_the_callers_arrays_without_copying_and_freezes_them() -> None:
    bev, ids, score = np.array([[10.0, 0, 0, 2, 1]]), np.array([7]), np.array([0.5])
    est = TrackEstimates.trusted(3, ids, Boxes.trusted(bev), score)
    assert est.boxes.bev is bev and est.track_id is ids and est.score is score
    assert not bev.flags.writeable and not ids.flags.writeable
    est.check()  # a valid record passes the boundary check


def test_a_trusted_record_that_breaks_a_rule_fails_its_boundary_check() -> None:
    def estimates(bev: np.ndarray, ids: np.ndarray, score: np.ndarray) -> TrackEstimates:
        return TrackEstimates.trusted(0, ids, Boxes.trusted(bev), score)

    good = np.array([[10.0, 0, 0, 2, 1], [20.0, 0, 0, 2, 1]])
    nan = good.copy()
    nan[1, 0] = np.nan
    cases = [
        (estimates(nan, np.array([1, 2]), np.array([0.5, 0.5])), "NaN or infinity"),
        (estimates(good, np.array([1, 1]), np.array([0.5, 0.5])), "track ids are not unique"),
        (estimates(good, np.array([1, 2]), np.array([0.5, 0.0])), r"scores must lie in \(0, 1\]"),
        (estimates(good, np.array([1, 2], np.int32), np.array([0.5, 0.5])), "track_id must be a int64 array"),
        (estimates(good[:, :4].copy(), np.array([1, 2]), np.array([0.5, 0.5])), r"shape \(N, 5\)"),
    ]
    for record, message in cases:
        with pytest.raises(RecordError, match=message):
            record.check()
    batch = Detections.trusted(0, Boxes.trusted(good), np.ones(2), np.array([0.5, 1.5]), np.tile(np.eye(5), (2, 1, 1)))
    with pytest.raises(RecordError, match=r"probability must lie in \[0, 1\]"):
        batch.check()


def test_the_constructor_and_the_boundary_check_accept_the_same_valid_records() -> None:
    est = TrackEstimates(0, [1, 2], _boxes(2), [0.5, 1.0], {10: _boxes(2)})
    est.check()
    Detections(0, _boxes(2), [1.0, 2.0], [0.5, 1.0], np.tile(np.eye(5), (2, 1, 1)), "s").check()
