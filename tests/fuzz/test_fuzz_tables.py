"""Fuzzing the estimate-table reader (KITTI tracking result text, as the runner writes and evaluation reads)."""

from __future__ import annotations

import numpy as np
from fuzz_support import (
    KITTI,
    TextCase,
    assert_finite,
    check_missing_and_directory,
    edited,
    fuzz_pair,
    real_lines,
    run_text_case,
    scratch_dir,
    text_cases,
)
from hypothesis import strategies as st

from framework.estimates import EstimateTable
from framework.ground_truth import DONTCARE
from framework.kitti.calib import read_calibration
from framework.kitti.labels import read_tracking_labels
from framework.kitti.parsing import MAX_FRAME
from framework.types import Boxes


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


#: Found by this fuzzing: a frame of 3.5 read as 3, of 1e308 as garbage (undefined int64 cast), negative
#: sizes and an overflowing centre height rejected without naming the file.
EXAMPLES = [(edited(WRITTEN[0], c0="3.5"),), (edited(WRITTEN[0], c0="1e308"),), (edited(WRITTEN[0], c11="-1.6"),),
            (edited(WRITTEN[0], c10="1.7e308", c14="-1.7e308"),)]

test_estimate_table_fuzz_fast, test_estimate_table_fuzz = fuzz_pair(_table, [cases()], 30, 1000, EXAMPLES)


def test_estimate_table_reads_back_what_it_wrote() -> None:
    with scratch_dir() as root:
        (root / "0000.txt").write_text("\n".join(WRITTEN) + "\n")
        table = EstimateTable.read_kitti_text(root / "0000.txt")
        sane(table)
        assert len(table) == len(WRITTEN) > 100


def test_estimate_table_missing_file_and_directory() -> None:
    check_missing_and_directory("estimate table (KITTI result text)", EstimateTable.read_kitti_text, "0042.txt")
