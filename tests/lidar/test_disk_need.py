"""Before simulating, the lidar cache says how much it will write and refuses when the disk has no room."""

from __future__ import annotations

import logging
from collections import namedtuple
from pathlib import Path

import pytest

from framework.errors import ConfigError
from framework.lidar import disk_need
from framework.lidar.disk_need import SWEEP_BYTES, check_disk_for, missing_sweeps

Usage = namedtuple("Usage", "total used free")


def _cache(tmp_path: Path, sequence: int, frames: range, size: int = 1000) -> Path:
    folder = tmp_path / "key" / f"{sequence:04d}"
    folder.mkdir(parents=True)
    for frame in frames:
        (folder / f"{frame:06d}.bin").write_bytes(b"\0" * size)
    return tmp_path / "key"


def test_missing_sweeps_counts_the_scenes_frames_not_in_the_cache(tmp_path: Path):
    directory = _cache(tmp_path, 3, range(0, 10))
    assert missing_sweeps(directory, [(3, 5, 20), (4, 0, 7)]) == (10 + 7, 10, 10_000)  # frames 10-19 of 3, 0-6 of 4
    assert missing_sweeps(directory, [(3, 0, 10)])[0] == 0


def test_nothing_to_write_checks_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    directory = _cache(tmp_path, 1, range(0, 5))
    monkeypatch.setattr(disk_need.shutil, "disk_usage", lambda _: pytest.fail("no disk check expected"))
    assert check_disk_for(directory, [(1, 0, 5)]) == 0


def test_a_disk_without_room_is_refused_in_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setattr(disk_need.shutil, "disk_usage", lambda _: Usage(0, 0, 2 * 2**30))
    with pytest.raises(ConfigError, match=r"simulating 3000 sweeps needs about 2\.2 GB and 2\.0 GB are free"):
        check_disk_for(tmp_path / "cache" / "key", [(7, 0, 3000)])


def test_a_large_write_is_announced_with_its_size(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                  caplog: pytest.LogCaptureFixture):
    monkeypatch.setattr(disk_need.shutil, "disk_usage", lambda _: Usage(0, 0, 100 * 2**30))
    directory = _cache(tmp_path, 2, range(0, 4), size=2_000_000)  # the cache's own mean size is used
    with caplog.at_level(logging.WARNING):
        need = check_disk_for(directory, [(2, 0, 504)])
    assert need == 500 * 2_000_000
    assert "simulating 500 sweeps writes about 0.9 GB" in caplog.text
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        assert check_disk_for(tmp_path / "other", [(2, 0, 10)]) == 10 * SWEEP_BYTES
    assert caplog.text == ""  # a few sweeps: not worth a line
