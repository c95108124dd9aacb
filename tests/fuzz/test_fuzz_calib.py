"""Fuzzing the calibration reader, in both key spellings (object devkit ``R0_rect:`` and tracking ``R_rect``)."""

from __future__ import annotations

from fuzz_support import (
    KITTI,
    KITTI_OBJECT,
    TextCase,
    assert_finite,
    check_missing_and_directory,
    fuzz_pair,
    real_lines,
    run_text_case,
    text_cases,
)
from hypothesis import strategies as st

from framework.kitti.calib import read_calibration
from framework.types import Calibration

OBJECT_STYLE = [real_lines(KITTI / "training" / "calib" / f"{s:04d}.txt") for s in (0, 14, 19)] + [
    real_lines(KITTI_OBJECT / "training" / "calib" / "000003.txt")]

#: The official tracking download's spelling: ``R_rect``/``Tr_velo_cam``/``Tr_imu_velo`` with a space and
#: no colon, plus its ``calib_time`` line.
_TRACKING_KEYS = {"R0_rect:": "R_rect", "Tr_velo_to_cam:": "Tr_velo_cam", "Tr_imu_to_velo:": "Tr_imu_velo"}


def _tracking_style(lines: list[str]) -> list[str]:
    out = ["calib_time: 09-Jan-2012 13:57:47"]
    for line in lines:
        key, _, rest = line.partition(" ")
        out.append(f"{_TRACKING_KEYS.get(key, key)} {rest}")
    return out


TRACKING_STYLE = [_tracking_style(lines) for lines in OBJECT_STYLE]

#: Where no line applies: the file as a whole lacks a key.
FILE_LEVEL = ("empty file", "file not found", "UTF-8", "directory", "cannot read", "missing calibration key")


def sane(calibration: Calibration) -> None:
    assert calibration.P2.shape == (3, 4) and calibration.R0_rect.shape == (3, 3)
    assert calibration.Tr_velo_to_cam.shape == calibration.Tr_imu_to_velo.shape == (3, 4)
    assert_finite(calibration.P2, calibration.R0_rect, calibration.Tr_velo_to_cam, calibration.Tr_imu_to_velo)


def cases(files: list[list[str]]) -> st.SearchStrategy[TextCase]:
    return st.sampled_from(files).flatmap(lambda lines: text_cases(lines, duplicates_dirty=True))


def _object_style(case: TextCase) -> None:
    # A key given twice is reported on its second line, which may be an untouched one: no line rule.
    run_text_case("calibration (object keys R0_rect:)", read_calibration, case, "0042.txt", sane,
                  file_level=FILE_LEVEL, line_rule=False)


def _tracking_style_case(case: TextCase) -> None:
    run_text_case("calibration (tracking keys R_rect)", read_calibration, case, "0042.txt", sane,
                  file_level=FILE_LEVEL, line_rule=False)


def _bom_first(lines: list[str]) -> TextCase:
    """P2 first behind a UTF-8 byte-order mark: the key used to read as '\\ufeffP2' and went "missing"."""
    text = "\n".join([lines[2], *lines[:2], *lines[3:]]) + "\n"
    return TextCase(("\ufeff" + text).encode(), text.encode(), frozenset(), ("BOM before P2",))


test_calibration_object_keys_fuzz_fast, test_calibration_object_keys_fuzz = fuzz_pair(
    _object_style, [cases(OBJECT_STYLE)], 25, 800, [(_bom_first(OBJECT_STYLE[0]),)])
test_calibration_tracking_keys_fuzz_fast, test_calibration_tracking_keys_fuzz = fuzz_pair(
    _tracking_style_case, [cases(TRACKING_STYLE)], 25, 800, [(_bom_first(TRACKING_STYLE[0][1:]),)])


def test_calibration_tracking_style_reads_like_object_style() -> None:
    """The renamed real files parse to the same matrices (else the fuzzing above would start from errors)."""
    from fuzz_support import assert_same, scratch_dir

    with scratch_dir() as root:
        for a, b in zip(OBJECT_STYLE, TRACKING_STYLE, strict=True):
            (root / "a.txt").write_text("\n".join(a) + "\n")
            (root / "b.txt").write_text("\n".join(b) + "\n")
            assert_same(read_calibration(root / "a.txt"), read_calibration(root / "b.txt"))


def test_calibration_missing_file_and_directory() -> None:
    check_missing_and_directory("calibration (object keys R0_rect:)", read_calibration, "0042.txt")
