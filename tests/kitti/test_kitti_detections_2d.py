"""2-D detection reader (RRC ``frame,x1,y1,x2,y2,score``): real files, frame gaps, every bad-input message."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from framework.errors import InputError, RecordError
from framework.kitti.detections import RawDetections2D, read_2d_detections
from framework.kitti.layout import default_root

RRC = default_root() / "detections" / "rrc_2d_car"
FIRST_LINE = "0,296.021000,160.173000,452.297000,288.372000,0.529230"


def test_real_sequence0_first_rows_and_counts() -> None:
    frames = read_2d_detections(RRC / "0000.txt")
    assert list(frames) == list(range(154))  # last frame in the file is 153
    first = frames[0]
    assert first.frame == 0 and len(first) == 1
    np.testing.assert_allclose(first.bbox2d[0], [296.021, 160.173, 452.297, 288.372])
    np.testing.assert_allclose(first.score, [0.52923])
    assert sum(len(f) for f in frames.values()) == 513  # wc -l of the file


def test_every_embedded_file_reads_with_probability_scores() -> None:
    total = sum(len(f) for s in range(21) for f in read_2d_detections(RRC / f"{s:04d}.txt", (0.0, 1.0)).values())
    assert total == 27046  # wc -l over the 21 files


def test_gaps_are_empty_frames_and_rows_keep_file_order(tmp_path: Path) -> None:
    path = tmp_path / "0003.txt"
    path.write_text("4,10,20,30,40,0.9\n\n1,1,2,3,4,0.5\n4,50,60,70,80,0.7\n")
    frames = read_2d_detections(path)
    assert list(frames) == [0, 1, 2, 3, 4]
    assert [len(frames[f]) for f in range(5)] == [0, 1, 0, 0, 2]
    np.testing.assert_allclose(frames[4].score, [0.9, 0.7])
    assert frames[0].bbox2d.shape == (0, 4) and frames[2].frame == 2


def test_records_are_read_only() -> None:
    frame = read_2d_detections(RRC / "0000.txt")[0]
    with pytest.raises(ValueError, match="read-only"):
        frame.score[0] = 0.0
    with pytest.raises(RecordError, match="2 image boxes, 1 scores"):
        RawDetections2D(0, np.zeros((2, 4)), np.zeros(1))
    assert len(RawDetections2D.empty(3)) == 0


CASES = {
    "too few columns": ("0,296.0,160.1,452.2,288.3", r"expected 6 comma-separated numbers \(frame, x1, y1, x2, y2, "
                                                     r"score\), got 5"),
    "too many columns": (FIRST_LINE + ",1", r"got 7"),
    "non-number": (FIRST_LINE.replace("452.297000", "45x"), r"number in column 4 \(x2\), got '45x'"),
    "nan": (FIRST_LINE.replace("0.529230", "nan"), r"finite number in column 6 \(score\)"),
    "x2 < x1": ("0,300,160,200,288,0.5", r"image box with x2 >= x1, got x1, y1, x2, y2 = \[300.0, 160.0, 200.0"),
    "y2 < y1": ("0,100,160,200,150,0.5", r"image box with y2 >= y1"),
    "negative frame": ("-1,100,160,200,250,0.5", r"integer in 0..99999 in column 1 \(frame\), got '-1'"),
    "fractional frame": ("2.5,100,160,200,250,0.5", r"integer in 0..99999 in column 1 \(frame\)"),
    "score out of range": ("0,100,160,200,250,1.5", r"score in \[0.0, 1.0\] in column 6 \(score\), got 1.5"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_line_names_file_line_and_expectation(tmp_path: Path, case: str) -> None:
    bad, pattern = CASES[case]
    path = tmp_path / "0000.txt"
    path.write_text("\n".join([FIRST_LINE, FIRST_LINE, bad, FIRST_LINE]) + "\n")
    with pytest.raises(InputError, match=pattern) as info:
        read_2d_detections(path, score_range=(0.0, 1.0))
    message = str(info.value)
    assert message.startswith(f"{path}:3: ") and "\n" not in message


def test_score_range_is_optional(tmp_path: Path) -> None:
    path = tmp_path / "0000.txt"
    path.write_text("0,100,160,200,250,7.5\n")
    assert read_2d_detections(path)[0].score[0] == 7.5


def test_missing_and_empty_files(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="file not found"):
        read_2d_detections(tmp_path / "0009.txt")
    (tmp_path / "0009.txt").write_text("\n")
    with pytest.raises(InputError, match=r"empty file: expected lines of 6 comma-separated numbers"):
        read_2d_detections(tmp_path / "0009.txt")
