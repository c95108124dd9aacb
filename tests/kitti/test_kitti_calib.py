"""KITTI calibration reader: both key spellings, and malformed input."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from framework.errors import InputError
from framework.kitti.calib import read_calibration
from framework.kitti.layout import default_root

CALIB = default_root() / "training" / "calib"


def _copy(tmp_path: Path, sequence: int = 0) -> tuple[Path, list[str]]:
    path = tmp_path / f"{sequence:04d}.txt"
    shutil.copy(CALIB / f"{sequence:04d}.txt", path)
    return path, path.read_text().splitlines()


def test_calibration_embedded_files_read() -> None:
    calibs = [read_calibration(CALIB / f"{s:04d}.txt") for s in range(21)]
    c = calibs[0]
    assert c.P2.shape == (3, 4) and c.R0_rect.shape == (3, 3)
    assert c.P2[0, 0] == pytest.approx(721.5377)
    assert c.P2[0, 3] == pytest.approx(44.85728)
    assert c.Tr_imu_to_velo[0, 3] == pytest.approx(-0.8086759)
    for calib in calibs:
        # Rotations must be (nearly) orthonormal: a reader that mixed up rows would break this.
        for rot in (calib.R0_rect, calib.Tr_velo_to_cam[:, :3], calib.Tr_imu_to_velo[:, :3]):
            np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-5)


def test_calibration_tracking_key_names_equal_object_names(tmp_path: Path) -> None:
    path, lines = _copy(tmp_path)
    renamed = []
    for line in lines:
        key, _, rest = line.partition(":")
        if key == "R0_rect":
            line = "R_rect" + rest  # space, no colon
        elif key == "Tr_velo_to_cam":
            line = "Tr_velo_cam:" + rest
        elif key == "Tr_imu_to_velo":
            line = "Tr_imu_velo\t" + rest.strip()
        renamed.append(line)
    renamed.insert(0, "calib_time: 09-Jan-2012 13:57:47")
    path.write_text("\n".join(renamed) + "\n")
    a, b = read_calibration(CALIB / "0000.txt"), read_calibration(path)
    for name in ("P2", "R0_rect", "Tr_velo_to_cam", "Tr_imu_to_velo"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_calibration_missing_key_is_named(tmp_path: Path) -> None:
    path, lines = _copy(tmp_path)
    path.write_text("\n".join(line for line in lines if not line.startswith("Tr_imu_to_velo")) + "\n")
    with pytest.raises(InputError, match=r"0000\.txt: missing calibration key Tr_imu_to_velo or Tr_imu_velo"):
        read_calibration(path)


MALFORMED = {
    "truncated line": (lambda line: line[: len(line) // 2], r"expected 12 numbers after P2, got \d+"),
    "extra number": (lambda line: line + " 1.0", r"expected 12 numbers after P2, got 13"),
    "non-number": (lambda line: line.replace("7.215377000000e+02", "7.2x", 1), r"got '7\.2x'"),
    "nan": (lambda line: line.replace("7.215377000000e+02", "nan", 1), r"finite numbers after P2"),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_calibration_malformed_line_names_file_and_line(tmp_path: Path, case: str) -> None:
    path, lines = _copy(tmp_path)
    assert lines[2].startswith("P2:")
    edit, message = MALFORMED[case]
    lines[2] = edit(lines[2].rstrip())
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=message) as info:
        read_calibration(path)
    assert f"{path}:3:" in str(info.value)


def test_calibration_duplicate_key_raises(tmp_path: Path) -> None:
    path, lines = _copy(tmp_path)
    path.write_text("\n".join([*lines, lines[2]]) + "\n")
    with pytest.raises(InputError, match=rf"{len(lines) + 1}: expected P2 once"):
        read_calibration(path)


def test_calibration_empty_file_raises(tmp_path: Path) -> None:
    path = tmp_path / "0000.txt"
    path.write_text("\n")
    with pytest.raises(InputError, match=r"0000\.txt: empty file"):
        read_calibration(path)


def test_calibration_missing_file_raises(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"0099\.txt: file not found"):
        read_calibration(tmp_path / "0099.txt")
