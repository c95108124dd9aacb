"""Velodyne reader: layout, the float32 N×4 format and bad files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from framework.errors import InputError
from framework.kitti.lidar import read_velodyne, velodyne_path


def test_velodyne_path_layout() -> None:
    assert velodyne_path("/kitti", 3, 17) == Path("/kitti/training/velodyne/0003/000017.bin")


def test_velodyne_round_trip(tmp_path: Path) -> None:
    points = np.random.default_rng(0).normal(size=(1000, 4)).astype(np.float32)
    path = tmp_path / "000000.bin"
    points.tofile(path)
    read = read_velodyne(path)
    assert read.dtype == np.float32 and read.shape == (1000, 4)
    np.testing.assert_array_equal(read, points)


@pytest.mark.parametrize("size", [15, 17, 1000 * 16 + 4])
def test_velodyne_wrong_size_names_size(tmp_path: Path, size: int) -> None:
    path = tmp_path / "000001.bin"
    path.write_bytes(b"\0" * size)
    with pytest.raises(InputError, match=rf"000001\.bin: .*multiple of 16 bytes\), got {size} bytes"):
        read_velodyne(path)


def test_velodyne_empty_missing_and_nan(tmp_path: Path) -> None:
    empty = tmp_path / "000002.bin"
    empty.write_bytes(b"")
    with pytest.raises(InputError, match=r"000002\.bin: .*got 0 bytes"):
        read_velodyne(empty)
    with pytest.raises(InputError, match=r"000003\.bin: file not found"):
        read_velodyne(tmp_path / "000003.bin")
    points = np.zeros((10, 4), np.float32)
    points[7, 2] = np.nan
    bad = tmp_path / "000004.bin"
    points.tofile(bad)
    with pytest.raises(InputError, match=r"000004\.bin: expected finite point coordinates, point 7"):
        read_velodyne(bad)
