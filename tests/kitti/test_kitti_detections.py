"""Detection readers: AB3DMOT CSV, KITTI-object per-frame files, layout detection, bad input."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import numpy as np
import pytest

from framework.errors import InputError
from framework.kitti.detections import (
    RawDetections,
    read_detections,
    read_object_folder,
    read_object_frame,
    read_sequence_csv,
)
from framework.kitti.layout import default_root
from framework.types import wrap_angle

POINTRCNN = default_root() / "detections" / "pointrcnn"
FIRST_LINE = ("0,2,298.3125,165.1800,458.2292,293.4391,8.2981,1.9605,1.8137,4.7549,-4.5720,1.8435,13.5308,"
              "-2.1125,-1.7867")


def _object_line(csv_line: str, kind: str = "Car") -> str:
    """The KITTI-object text form of one AB3DMOT CSV line (type first, score last)."""
    v = csv_line.split(",")
    frame_fields = [kind, "0.00", "0", v[14], *v[2:6], *v[7:14], v[6]]
    return " ".join(frame_fields)


def test_csv_sequence0_frame0_first_detection() -> None:
    detections = read_sequence_csv(POINTRCNN / "0000.txt")
    assert list(detections) == list(range(154))
    first = detections[0]
    assert len(first) == 3 and first.frame == 0
    np.testing.assert_allclose(first.score, [8.2981, 1.3104, -0.4501])
    np.testing.assert_allclose(first.bbox2d[0], [298.3125, 165.18, 458.2292, 293.4391])
    np.testing.assert_allclose(first.boxes.bev[0], [13.5308, 4.572, wrap_angle(1.5 * np.pi + 2.1125),
                                                    4.7549 / 2, 1.8137 / 2])
    np.testing.assert_allclose([first.boxes.z[0], first.boxes.half_height[0]], [-(1.8435 - 1.9605 / 2), 1.9605 / 2])


@pytest.mark.parametrize(("sequence", "rows"), [(0, 1054), (12, 248), (19, 4699)])
def test_csv_row_counts_match_file_lines(sequence: int, rows: int) -> None:
    # Rows per file counted with wc -l; all are type 2 (Car), so none may be dropped.
    detections = read_sequence_csv(POINTRCNN / f"{sequence:04d}.txt")
    assert sum(len(d) for d in detections.values()) == rows


@pytest.mark.slow
def test_csv_all_embedded_sequences_read_fast() -> None:
    start = time.process_time()
    total = sum(len(d) for s in range(21) for d in read_sequence_csv(POINTRCNN / f"{s:04d}.txt").values())
    elapsed = time.process_time() - start
    assert total == 48553
    assert elapsed < 2.0


def test_csv_gaps_and_type_filter(tmp_path: Path) -> None:
    pedestrian = "3,1" + FIRST_LINE[3:]
    car_late = "4" + FIRST_LINE[1:]
    path = tmp_path / "0005.txt"
    path.write_text("\n".join([car_late, FIRST_LINE, pedestrian]) + "\n")
    cars = read_sequence_csv(path)
    assert list(cars) == [0, 1, 2, 3, 4]
    assert [len(cars[f]) for f in range(5)] == [1, 0, 0, 0, 1]
    everything = read_sequence_csv(path, keep_types=(1, 2))
    assert len(everything[3]) == 1


def test_object_frame_matches_csv_row(tmp_path: Path) -> None:
    path = tmp_path / "000000.txt"
    path.write_text(_object_line(FIRST_LINE) + "\n" + _object_line(FIRST_LINE, "Pedestrian") + "\n")
    frame = read_object_frame(path, 0)
    csv = read_sequence_csv(POINTRCNN / "0000.txt")[0]
    assert len(frame) == 1
    np.testing.assert_allclose(frame.boxes.bev, csv.boxes.bev[:1])
    np.testing.assert_allclose(frame.score, csv.score[:1])
    np.testing.assert_allclose(frame.bbox2d, csv.bbox2d[:1])
    assert len(read_object_frame(path, 0, keep_types=("Car", "Pedestrian"))) == 2


def test_object_frame_empty_file_means_no_detections(tmp_path: Path) -> None:
    path = tmp_path / "000007.txt"
    path.write_text("")
    empty = read_object_frame(path, 7)
    assert len(empty) == 0 and empty.frame == 7 and empty.bbox2d.shape == (0, 4)


def _per_frame_files(folder: Path, names: list[str]) -> None:
    for name in names:
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_text(_object_line(FIRST_LINE) + "\n")


@pytest.mark.parametrize("layout", ["subfolder", "pdfmht"])
def test_object_folder_layouts(tmp_path: Path, layout: str) -> None:
    frames = [0, 1, 3]
    names = [f"0002/{f:06d}.txt" if layout == "subfolder" else f"02f{f:04d}.txt" for f in frames]
    _per_frame_files(tmp_path, [*names, "0002/readme.md" if layout == "subfolder" else "03f0000.txt"])
    detections = read_object_folder(tmp_path, 2)
    assert list(detections) == [0, 1, 2, 3]
    assert [len(detections[f]) for f in range(4)] == [1, 1, 0, 1]
    assert read_detections(tmp_path, 2).keys() == detections.keys()


def test_read_detections_prefers_csv(tmp_path: Path) -> None:
    shutil.copy(POINTRCNN / "0000.txt", tmp_path / "0000.txt")
    _per_frame_files(tmp_path, ["0000/000000.txt"])
    assert len(read_detections(tmp_path, 0)) == 154


def test_read_detections_missing_lists_paths_tried(tmp_path: Path) -> None:
    with pytest.raises(InputError) as info:
        read_detections(tmp_path, 4)
    message = str(info.value)
    for tried in ("0004.txt", "0004/NNNNNN.txt", "04fFFFF.txt"):
        assert tried in message
    assert "\n" not in message


def test_raw_detections_are_read_only() -> None:
    frame = read_sequence_csv(POINTRCNN / "0000.txt")[0]
    with pytest.raises(ValueError, match="read-only"):
        frame.score[0] = 0.0
    with pytest.raises(AttributeError):
        frame.frame = 3  # type: ignore[misc]
    assert len(RawDetections.empty(5)) == 0


CSV_CASES = {
    "truncated line": (lambda line: line[: len(line) // 2], r"expected 15 comma-separated numbers \(frame, type, x1"),
    "extra column": (lambda line: line + ",0.5", r"got 16"),
    "empty cell": (lambda line: line.replace(",8.2981,", ",,"), r"number in column 7 \(score\), got ''"),
    "non-number": (lambda line: line.replace("8.2981", "8.2.981"), r"column 7 \(score\), got '8\.2\.981'"),
    "nan": (lambda line: line.replace("13.5308", "NaN"), r"finite number in column 13 \(z\)"),
    "negative frame": (lambda line: "-1" + line[1:], r"integer in 0\.\.99999 in column 1 \(frame\)"),
    "negative size": (lambda line: line.replace("4.7549", "-4.7549"), r"non-negative box sizes"),
}


@pytest.mark.parametrize("case", sorted(CSV_CASES))
def test_csv_malformed_line_names_file_and_line(tmp_path: Path, case: str) -> None:
    path = tmp_path / "0000.txt"
    lines = (POINTRCNN / "0000.txt").read_text().splitlines()
    assert lines[0] == FIRST_LINE
    edit, message = CSV_CASES[case]
    lines[16] = edit(FIRST_LINE)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=message) as info:
        read_sequence_csv(path)
    assert f"{path}:17:" in str(info.value)


OBJECT_CASES = {
    "truncated line": (lambda line: line[: len(line) // 2], r"expected 16 space-separated columns"),
    "no score": (lambda line: line.rsplit(" ", 1)[0], r"got 15"),
    "non-number": (lambda line: line.replace("298.3125", "2983l25"), r"column 5 \(x1\), got '2983l25'"),
    "inf": (lambda line: line.replace("8.2981", "-inf"), r"finite number in column 16 \(score\)"),
}


@pytest.mark.parametrize("case", sorted(OBJECT_CASES))
def test_object_frame_malformed_line_names_file_and_line(tmp_path: Path, case: str) -> None:
    path = tmp_path / "02f0010.txt"
    edit, message = OBJECT_CASES[case]
    good = _object_line(FIRST_LINE)
    path.write_text("\n".join([good, good, edit(good)]) + "\n")
    with pytest.raises(InputError, match=message) as info:
        read_object_frame(path, 10)
    assert f"{path}:3:" in str(info.value)


def test_detections_empty_and_missing_files_raise(tmp_path: Path) -> None:
    empty = tmp_path / "0001.txt"
    empty.write_text("\n")
    with pytest.raises(InputError, match=r"0001\.txt: empty file"):
        read_sequence_csv(empty)
    with pytest.raises(InputError, match=r"0002\.txt: file not found"):
        read_sequence_csv(tmp_path / "0002.txt")
    with pytest.raises(InputError, match=r"000003\.txt: file not found"):
        read_object_frame(tmp_path / "000003.txt", 3)
