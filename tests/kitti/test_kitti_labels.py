"""KITTI tracking label reader: facts the evaluation's n_gt depends on, and malformed input."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import numpy as np
import pytest

from framework.errors import InputError
from framework.ground_truth import CATEGORY_CODES
from framework.kitti.labels import read_tracking_labels
from framework.kitti.layout import default_root
from framework.types import wrap_angle

LABELS = default_root() / "training" / "label_02"

#: PROVENANCE.md's frame-count table (last labelled frame + 1).
FRAME_COUNTS = {0: 154, 1: 447, 2: 233, 3: 144, 4: 314, 5: 297, 6: 270, 7: 800, 8: 390, 9: 803, 10: 294,
                11: 373, 12: 78, 13: 340, 14: 106, 15: 376, 16: 209, 17: 145, 18: 339, 19: 1059, 20: 837}

VAN_LINE = ("0 0 Van 0 0 -1.793451 296.744956 161.752147 455.226042 292.372804 2.000000 1.823255 4.433886 "
            "-4.552284 1.858523 13.410495 -2.115488")
DONTCARE_LINE = ("0 -1 DontCare -1 -1 -10.000000 219.310000 188.490000 245.500000 218.560000 -1000.000000 "
                 "-1000.000000 -1000.000000 -10.000000 -1.000000 -1.000000 -1.000000")


def _write(tmp_path: Path, lines: list[str], name: str = "0042.txt") -> Path:
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


def test_labels_sequence0_frame0_has_dontcare_van_cyclist_pedestrian() -> None:
    gt = read_tracking_labels(LABELS / "0000.txt")[0]
    c = CATEGORY_CODES
    assert gt.category.tolist() == [c["DontCare"], c["DontCare"], c["Van"], c["Cyclist"], c["Pedestrian"]]
    assert gt.track_id.tolist() == [-1, -1, 0, 1, 2]
    assert gt.occluded.tolist() == [-1, -1, 0, 0, 0]
    np.testing.assert_allclose(gt.bbox2d[0], [219.31, 188.49, 245.5, 218.56])
    # The Van (PROVENANCE example): h w l = 2.0 1.823255 4.433886, bottom centre (-4.552284, 1.858523, 13.410495).
    van = gt.boxes.take(np.array([2]))
    expected_heading = wrap_angle(1.5 * np.pi + 2.115488)
    np.testing.assert_allclose(van.bev[0], [13.410495, 4.552284, expected_heading, 4.433886 / 2, 1.823255 / 2])
    np.testing.assert_allclose([van.z[0], van.half_height[0]], [-(1.858523 - 1.0), 1.0])
    np.testing.assert_allclose(gt.bbox2d[2], [296.744956, 161.752147, 455.226042, 292.372804])


def test_labels_dontcare_gets_zero_size_box_at_origin() -> None:
    gt = read_tracking_labels(LABELS / "0000.txt")[0]
    dontcare = gt.category == CATEGORY_CODES["DontCare"]
    assert dontcare.sum() == 2
    np.testing.assert_array_equal(gt.boxes.bev[dontcare][:, [0, 1, 3, 4]], 0.0)
    np.testing.assert_array_equal(gt.boxes.z[dontcare], 0.0)
    np.testing.assert_array_equal(gt.boxes.half_height[dontcare], 0.0)


def test_labels_sequence0_category_totals() -> None:
    # Counted with awk on the file; the evaluation's n_gt (cars, vans as neighbours) rests on them.
    labels = read_tracking_labels(LABELS / "0000.txt")
    category = np.concatenate([gt.category for gt in labels.values()])
    assert len(category) == 1089
    assert (category == CATEGORY_CODES["Car"]).sum() == 243
    assert (category == CATEGORY_CODES["Van"]).sum() == 292
    assert (category == CATEGORY_CODES["DontCare"]).sum() == 378


@pytest.mark.parametrize("sequence", [0, 6, 7, 12, 13])
def test_labels_every_frame_present(sequence: int) -> None:
    labels = read_tracking_labels(LABELS / f"{sequence:04d}.txt")
    assert list(labels) == list(range(FRAME_COUNTS[sequence]))
    assert all(gt.frame == f for f, gt in labels.items())


def test_labels_unlabelled_frames_of_sequence7_are_empty() -> None:
    # Sequence 0007 has 800 frames of which 736 carry at least one label row (awk count).
    labels = read_tracking_labels(LABELS / "0007.txt")
    empty = [f for f, gt in labels.items() if len(gt) == 0]
    assert len(empty) == 800 - 736
    assert all(labels[f].boxes.has_height for f in empty)


def test_labels_person_type_of_tracking_labels_is_person_sitting() -> None:
    labels = read_tracking_labels(LABELS / "0013.txt")
    gt = labels[51]
    assert CATEGORY_CODES["Person_sitting"] in gt.category[gt.track_id == 8]


def test_labels_synthetic_gap_and_unsorted_frames(tmp_path: Path) -> None:
    van3 = VAN_LINE.replace("0 0 Van", "3 5 Van", 1)
    path = _write(tmp_path, [van3, DONTCARE_LINE, VAN_LINE])
    labels = read_tracking_labels(path)
    assert list(labels) == [0, 1, 2, 3]
    assert [len(labels[f]) for f in range(4)] == [2, 0, 0, 1]
    assert labels[0].category.tolist() == [CATEGORY_CODES["DontCare"], CATEGORY_CODES["Van"]]
    assert labels[3].track_id.tolist() == [5]


def test_labels_tolerate_trailing_score_column(tmp_path: Path) -> None:
    labels = read_tracking_labels(_write(tmp_path, [VAN_LINE + " 0.87", DONTCARE_LINE]))
    assert len(labels[0]) == 2


def test_labels_blank_lines_keep_line_numbers(tmp_path: Path) -> None:
    path = _write(tmp_path, [VAN_LINE, "", VAN_LINE.replace("Van", "Bus")])
    with pytest.raises(InputError, match=r"0042\.txt:3: expected an object type .*'Bus'"):
        read_tracking_labels(path)


MALFORMED = {
    "truncated line": (lambda line: line[: len(line) // 2], r"expected 17 space-separated label columns"),
    "extra column": (lambda line: line + " 1 2", r"got 19"),
    "non-number": (lambda line: line.replace("296.744956", "29x6.7"), r"column 7 \(x1\), got '29x6.7'"),
    "nan": (lambda line: line.replace("13.410495", "nan"), r"finite number in column 16 \(z\)"),
    "inf": (lambda line: line.replace("-2.115488", "inf"), r"finite number in column 17 \(rot_y\)"),
    "fractional frame": (lambda line: "0.5" + line[1:], r"integer in 0\.\.99999 in column 1 \(frame\)"),
    "huge frame": (lambda line: "1e9" + line[1:], r"integer in 0\.\.99999 in column 1 \(frame\), got '1e9'"),
    "occlusion level": (lambda line: line.replace(" Van 0 0 ", " Van 0 4 "), r"integer in -1\.\.3 in column 5"),
    "unknown type": (lambda line: line.replace("Van", "Bus"), r"expected an object type"),
    "negative size": (lambda line: line.replace("4.433886", "-4.433886"), r"non-negative box sizes"),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_labels_malformed_line_names_file_and_line(tmp_path: Path, case: str) -> None:
    path = tmp_path / "0000.txt"
    shutil.copy(LABELS / "0000.txt", path)
    lines = path.read_text().splitlines()
    assert lines[2] == VAN_LINE
    edit, message = MALFORMED[case]
    lines[2] = edit(lines[2])
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=message) as info:
        read_tracking_labels(path)
    assert f"{path}:3:" in str(info.value)


def test_labels_empty_file_raises(tmp_path: Path) -> None:
    path = _write(tmp_path, ["", "  "])
    with pytest.raises(InputError, match=r"0042\.txt: empty file"):
        read_tracking_labels(path)


def test_labels_missing_file_raises(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"nope\.txt: file not found"):
        read_tracking_labels(tmp_path / "nope.txt")


@pytest.mark.slow
def test_labels_all_sequences_read_fast() -> None:
    start = time.process_time()  # CPU time: other processes on the machine must not fail the test
    counts = {s: len(read_tracking_labels(LABELS / f"{s:04d}.txt")) for s in FRAME_COUNTS}
    elapsed = time.process_time() - start
    assert counts == FRAME_COUNTS
    assert elapsed < 2.0
