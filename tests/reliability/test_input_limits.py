"""Inputs over a stated size are refused in one line before they are read.

Why: a 1 GB file where a label file belongs (a wrong path, a concatenation) used to be read whole,
2.3 GB of memory and 50 s, before its first line was rejected. Sparse files (``truncate``) stand in
for large ones here: they take no disk, and a reader that refused them without reading allocates
next to nothing.
"""

from __future__ import annotations

import os
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from framework.errors import InputError
from framework.inputs import recording
from framework.kitti import parsing
from framework.kitti.calib import read_calibration
from framework.kitti.labels import read_tracking_labels
from framework.kitti.layout import default_root
from framework.kitti.lidar import MAX_SWEEP_BYTES, read_velodyne, sweep_size
from framework.kitti.parsing import MAX_TEXT_BYTES, format_size, read_text
from framework.kitti.poses import read_poses
from framework.tree_check import check_tree

TEXT_LIMIT = ("text inputs are limited to 200 MB (expected a KITTI text file; the largest, label_02/0019.txt, "
              "is 1.5 MB)")
SWEEP_LIMIT = "velodyne sweeps are limited to 64 MB (expected one lidar sweep; a full HDL-64E sweep is about 2 MB)"


def _sparse(path: Path, size: int) -> Path:
    with path.open("wb") as handle:
        handle.truncate(size)
    return path


def _refused_quickly(read, path: Path) -> InputError:
    """The error of ``read(path)``, checked to come in well under a second and a megabyte."""
    tracemalloc.start()
    start = time.perf_counter()
    try:
        with pytest.raises(InputError) as raised:
            read(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert time.perf_counter() - start < 1.0
    assert peak < 2**20, f"{peak} bytes allocated: the file was read"
    return raised.value


def test_the_limits_are_stated() -> None:
    assert MAX_TEXT_BYTES == 200 * 2**20 and MAX_SWEEP_BYTES == 64 * 2**20
    largest_label = max(p.stat().st_size for p in (default_root() / "training" / "label_02").glob("*.txt"))
    assert format_size(largest_label) == "1.5 MB" and largest_label * 100 < MAX_TEXT_BYTES  # as the message says
    assert [format_size(n) for n in (2**30, 300 * 2**20, 1_594_388, 2048, 28)] == [
        "1.0 GB", "300 MB", "1.5 MB", "2 KB", "28 bytes"]


def test_a_1_gb_label_file_is_refused_before_reading(tmp_path: Path) -> None:
    path = _sparse(tmp_path / "0000.txt", 2**30)
    error = _refused_quickly(read_tracking_labels, path)
    assert str(error) == f"{path}: file is 1.0 GB; {TEXT_LIMIT}"
    assert error.line is None


@pytest.mark.parametrize("reader", [read_text, read_poses, read_calibration], ids=["text", "poses", "calib"])
def test_every_text_reader_has_the_limit(tmp_path: Path, reader) -> None:
    path = _sparse(tmp_path / "0000.txt", 300 * 2**20)
    assert str(_refused_quickly(reader, path)) == f"{path}: file is 300 MB; {TEXT_LIMIT}"


def test_a_file_that_grows_past_the_limit_while_read(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "0000.txt"
    path.write_text("0 1 2\n" * 10)
    monkeypatch.setattr(parsing, "MAX_TEXT_BYTES", 20)
    monkeypatch.setattr(parsing, "input_size", lambda *args: 10)  # the size when it was stat'ed
    with pytest.raises(InputError, match=r"0000\.txt: file grew past 20 bytes while being read"):
        read_text(path)


def test_an_oversized_sweep_is_refused_before_reading(tmp_path: Path) -> None:
    path = _sparse(tmp_path / "000000.bin", 100 * 2**20)
    assert str(_refused_quickly(read_velodyne, path)) == f"{path}: file is 100 MB; {SWEEP_LIMIT}"
    assert str(_refused_quickly(sweep_size, path)) == f"{path}: file is 100 MB; {SWEEP_LIMIT}"


def test_a_sweep_under_the_limit_is_read_and_recorded(tmp_path: Path) -> None:
    points = np.arange(40, dtype=np.float32).reshape(10, 4)
    path = tmp_path / "000000.bin"
    points.tofile(path)
    with recording() as ledger:
        np.testing.assert_array_equal(read_velodyne(path), points)
    assert list(ledger.files) == [str(path.resolve())]
    with recording() as ledger:
        read_velodyne(path, record=False)
    assert not ledger.files


def test_a_fifo_is_refused_instead_of_blocking(tmp_path: Path) -> None:
    path = tmp_path / "0000.txt"
    os.mkfifo(path)
    with pytest.raises(InputError, match=r"0000\.txt: expected a regular file, found a device, FIFO or socket"):
        read_text(path)


def test_broken_symlinks_and_loops_are_one_line(tmp_path: Path) -> None:
    broken, loop = tmp_path / "0000.txt", tmp_path / "0001.txt"
    broken.symlink_to(tmp_path / "gone.txt")
    loop.symlink_to(loop.name)
    with pytest.raises(InputError) as raised:
        read_text(broken)
    assert str(raised.value) == f"{broken}: file not found (broken symbolic link to {tmp_path / 'gone.txt'})"
    with pytest.raises(InputError) as raised:
        read_velodyne(loop)
    assert str(raised.value) == f"{loop}: cannot read file (Too many levels of symbolic links)"


def test_check_reports_an_oversized_sweep(tmp_path: Path) -> None:
    src, training = default_root() / "training", tmp_path / "training"
    for folder in ("label_02", "calib", "poses"):
        (training / folder).mkdir(parents=True)
        for name in ("0012.txt",):
            (training / folder / name).write_bytes((src / folder / name).read_bytes())
    folder = training / "velodyne" / "0012"
    folder.mkdir(parents=True)
    sweep = np.zeros((10, 4), np.float32).tobytes()
    for frame in range(78):
        (folder / f"{frame:06d}.bin").write_bytes(sweep)
    big = _sparse(folder / "000005.bin", 65 * 2**20)
    report = check_tree(tmp_path, [12])
    assert report.errors == [f"{big}: file is 65 MB; {SWEEP_LIMIT}"]
    assert report.table.loc[0, "velodyne"] == "78 sweeps, 1 MALFORMED"
