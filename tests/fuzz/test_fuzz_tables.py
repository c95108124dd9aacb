"""Fuzzing the estimate-table reader (KITTI tracking result text, as the runner writes and evaluation reads)."""

from __future__ import annotations

import numpy as np
import pytest
from fuzz_support import (
    KITTI,
    TextCase,
    assert_finite,
    check_missing_and_directory,
    fuzz_settings,
    real_lines,
    run_text_case,
    scratch_dir,
    text_cases,
)
from hypothesis import given
from hypothesis import strategies as st

from framework.kitti.calib import read_calibration
from framework.kitti.labels import read_tracking_labels
from framework.kitti.parsing import MAX_FRAME
from framework.tables import EstimateTable
from framework.types import DONTCARE, Boxes


def _written_lines() -> list[str]:
    """Lines written by :meth:`EstimateTable.to_kitti_text` for the labelled objects of sequence 0000, frames 0-59
    (every type but DontCare; the file calls them all Car, as a tracker's output does)."""
    labels = read_tracking_labels(KITTI / "training" / "label_02" / "0000.txt")
    frames, ids, bev = [], [], []
    for frame in range(60):
        gt = labels[frame]
        cars = gt.category != DONTCARE
        frames.append(np.full(int(cars.sum()), frame))
        ids.append(gt.track_id[cars])
        bev.append(gt.boxes.bev[cars])
    frame = np.concatenate(frames)
    score = np.linspace(0.05, 1.0, len(frame))
    table = EstimateTable(frame, np.concatenate(ids), Boxes(np.concatenate(bev)), score)
    with scratch_dir() as root:
        table.to_kitti_text(root / "0000.txt", read_calibration(KITTI / "training" / "calib" / "0000.txt"))
        return real_lines(root / "0000.txt")


WRITTEN = _written_lines()


def sane(table: EstimateTable) -> None:
    n = len(table)
    assert table.frame.shape == table.track_id.shape == table.score.shape == (n,)
    assert table.frame.dtype == np.int64 and table.track_id.dtype == np.int64
    assert np.all((table.frame >= 0) & (table.frame <= MAX_FRAME))
    assert np.all((table.score > 0) & (table.score <= 1))
    assert table.boxes.bev.shape == (n, 5) and np.all(table.boxes.bev[:, 3:5] >= 0)
    assert_finite(table.boxes.bev, table.score)


def cases() -> st.SearchStrategy[TextCase]:
    return text_cases(WRITTEN)


def _table(case: TextCase) -> None:
    run_text_case("estimate table (KITTI result text)", EstimateTable.read_kitti_text, case, "0042.txt", sane)


test_estimate_table_fuzz_fast = fuzz_settings(30)(given(cases())(_table))
test_estimate_table_fuzz = pytest.mark.slow(fuzz_settings(1000)(given(cases())(_table)))


def test_estimate_table_reads_back_what_it_wrote() -> None:
    with scratch_dir() as root:
        (root / "0000.txt").write_text("\n".join(WRITTEN) + "\n")
        table = EstimateTable.read_kitti_text(root / "0000.txt")
        sane(table)
        assert len(table) == len(WRITTEN) > 100


def test_estimate_table_missing_file_and_directory() -> None:
    check_missing_and_directory("estimate table (KITTI result text)", EstimateTable.read_kitti_text, "0042.txt")
