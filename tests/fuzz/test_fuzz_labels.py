"""Fuzzing the label readers: KITTI tracking ``label_02`` and KITTI object ``label_2``."""

from __future__ import annotations

import dataclasses

import numpy as np
from fuzz_support import (
    KITTI,
    KITTI_OBJECT,
    TextCase,
    assert_finite,
    check_missing_and_directory,
    edited,
    fuzz_pair,
    real_lines,
    run_text_case,
    text_cases,
)
from hypothesis import strategies as st

from framework.ground_truth import CATEGORY_CODES
from framework.kitti.labels import read_tracking_labels
from framework.kitti.parsing import MAX_FRAME
from framework.lidar.objects import read_object_labels

#: Sequences with every label type (0013 and 0019 spell the seated person "Person"); windows start in the
#: first 300 lines, where frame numbers are low (every frame up to the last one gets a record).
TRACKING = [real_lines(KITTI / "training" / "label_02" / f"{s:04d}.txt") for s in (0, 1, 12, 13, 19, 20)]
OBJECT = [real_lines(p) for p in sorted((KITTI_OBJECT / "training" / "label_2").glob("*.txt"))]


def tracking_cases() -> st.SearchStrategy[TextCase]:
    return st.sampled_from(TRACKING).flatmap(
        lambda lines: text_cases(lines, start_limit=300, whole_file=False, duplicates_dirty=True))


def object_cases() -> st.SearchStrategy[TextCase]:
    pool = [line for lines in OBJECT for line in lines]
    return st.one_of(st.sampled_from(OBJECT).flatmap(text_cases), text_cases(pool))


def sane_tracking(result: dict) -> None:
    assert isinstance(result, dict) and list(result) == list(range(len(result)))
    assert 1 <= len(result) <= MAX_FRAME + 1
    codes = set(CATEGORY_CODES.values())
    for frame, gt in result.items():
        n = len(gt)
        assert gt.frame == frame
        assert gt.category.shape == gt.truncated.shape == gt.occluded.shape == (n,)
        assert gt.bbox2d.shape == (n, 4) and gt.boxes.bev.shape == (n, 5)
        assert gt.boxes.z.shape == gt.boxes.half_height.shape == (n,)
        assert_finite(gt.truncated, gt.bbox2d, gt.boxes.bev, gt.boxes.z, gt.boxes.half_height)
        assert set(gt.category.tolist()) <= codes
        assert np.all((gt.occluded >= -1) & (gt.occluded <= 3)) and np.all(gt.track_id >= -1)
        assert np.all(gt.boxes.bev[:, 3:5] >= 0) and np.all(gt.boxes.half_height >= 0)


def sane_object(result: tuple) -> None:
    codes, boxes = result
    assert codes.shape == (len(boxes),) and boxes.bev.shape == (len(boxes), 5)
    assert set(codes.tolist()) <= set(CATEGORY_CODES.values()) - {CATEGORY_CODES["DontCare"]}
    assert_finite(boxes.bev, boxes.z, boxes.half_height)
    assert np.all(boxes.bev[:, 3:5] >= 0)


def _key(line: str) -> tuple[float, float] | None:
    """(frame, track id) of a label line as numbers, None when they are not two numbers."""
    cells = line.split()
    try:
        return float(cells[0]), float(cells[1])
    except (IndexError, ValueError):
        return None


def _with_repeats(case: TextCase) -> TextCase:
    """A repeated (frame, track id) is reported on its second line, which may be the untouched one of the pair:
    every line sharing the (frame, track id) of a mutated line counts as touched."""
    if case.dirty is None or case.data is None:
        return case
    text = case.data.decode("utf-8", errors="replace").replace("\r\n", "\n").replace("\r", "\n")
    keys = {n: _key(line.lstrip("\ufeff")) for n, line in enumerate(text.split("\n"), 1)}
    touched = {keys[n] for n in case.dirty if keys.get(n) is not None}
    return dataclasses.replace(case, dirty=case.dirty | {n for n, key in keys.items() if key in touched})


def _tracking(case: TextCase) -> None:
    run_text_case("labels (tracking label_02)", read_tracking_labels, _with_repeats(case), "0042.txt",
                  sane_tracking)


def _object(case: TextCase) -> None:
    run_text_case("labels (object label_2)", read_object_labels, case, "000042.txt", sane_object)


VAN, PEDESTRIAN = TRACKING[0][2], OBJECT[0][0]  # real lines: a tracking Van, an object-benchmark Pedestrian

#: The bugs this fuzzing found, kept as fixed examples: non-ASCII digits and ``1_0`` (Python's float reads
#: them, NumPy's parser does not: the error lost its line), a box whose centre height y - h/2 overflows
#: (error without the file), and a UTF-8 byte-order mark (first cell unreadable; now dropped).
TRACKING_EXAMPLES = [
    (edited(VAN, c5="١٢"),), (edited(VAN, c5="1_0"),), (edited(VAN, c10="1.7e308", c14="-1.7e308"),),
    (TextCase(b"\xef\xbb\xbf" + VAN.encode() + b"\n", (VAN + "\n").encode(), frozenset(), ("BOM",)),),
]
OBJECT_EXAMPLES = [(edited(PEDESTRIAN, c1="０.5"),), (edited(PEDESTRIAN, c8="1.7e308", c12="-1.7e308"),)]

test_tracking_labels_fuzz_fast, test_tracking_labels_fuzz = fuzz_pair(_tracking, [tracking_cases()], 40, 1500,
                                                                      TRACKING_EXAMPLES)
test_object_labels_fuzz_fast, test_object_labels_fuzz = fuzz_pair(_object, [object_cases()], 25, 800,
                                                                  OBJECT_EXAMPLES)


def test_label_readers_missing_file_and_directory() -> None:
    check_missing_and_directory("labels (tracking label_02)", read_tracking_labels, "0042.txt")
    check_missing_and_directory("labels (object label_2)", read_object_labels, "000042.txt")
