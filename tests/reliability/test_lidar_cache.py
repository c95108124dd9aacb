"""The simulated-lidar cache uses a sweep only if it matches its manifest (issue 13, "Results you can trust").

A truncated sweep, another frame's sweep, a sweep without a manifest entry and a junk manifest are
all re-simulated (with one warning line, never a traceback), and the re-simulated sweep is the
original one byte for byte; the cache directory changes when the simulator's code does; two
processes filling one cache leave a manifest that vouches for every sweep. Three frames of
sequence 0 keep this fast (~35 ms per simulated sweep).
"""

from __future__ import annotations

import json
import logging
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from framework import inputs
from framework.config import REPO_ROOT
from framework.kitti.layout import default_root
from framework.lidar import simulator
from framework.lidar.cache import LidarCache
from framework.lidar.simulator import SimulatorParams, simulate_tracking_frame

SEQUENCE = 0
FRAMES = (0, 1, 2)


@pytest.fixture(scope="module")
def pristine(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A cache holding frames 0–2 of sequence 0, simulated once per module (tests copy it)."""
    cache_dir = tmp_path_factory.mktemp("pristine")
    cache = LidarCache(cache_dir)
    for frame in FRAMES:
        cache.sweep(default_root(), SEQUENCE, frame)
    assert cache.simulated == len(FRAMES)
    return cache_dir


@pytest.fixture
def cache_dir(pristine: Path, tmp_path: Path) -> Path:
    target = tmp_path / "cache"
    shutil.copytree(pristine, target)
    return target


def _original(pristine: Path, frame: int) -> bytes:
    return LidarCache(pristine).path(SEQUENCE, frame).read_bytes()


def _warnings(caplog: pytest.LogCaptureFixture) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING and "lidar cache" in r.getMessage()]


def test_matching_sweeps_are_read_without_simulating_and_the_manifest_is_recorded(
        cache_dir: Path, pristine: Path, caplog: pytest.LogCaptureFixture) -> None:
    cache = LidarCache(cache_dir)
    with inputs.recording() as ledger:
        sweeps = [cache.sweep(default_root(), SEQUENCE, f) for f in FRAMES]
    assert cache.simulated == 0 and cache.rejected == 0 and not _warnings(caplog)
    for frame, points in zip(FRAMES, sweeps, strict=True):
        assert points.astype("<f4").tobytes() == _original(pristine, frame)
    manifest = cache.manifest_path(SEQUENCE)
    recorded = ledger.finish()
    # the manifest stands for the sweeps in the ledger; the sweeps themselves are not recorded
    assert recorded == {str(manifest.resolve()): inputs.file_digest(manifest)}
    lines = [json.loads(line) for line in manifest.read_text().splitlines()]
    assert sorted(line["frame"] for line in lines) == list(FRAMES)
    assert all(line["bytes"] == len(_original(pristine, line["frame"])) for line in lines)


@pytest.mark.parametrize("damage", ["truncated", "other frame", "same size, other bytes"])
def test_a_damaged_sweep_is_re_simulated_with_a_warning(cache_dir: Path, pristine: Path, damage: str,
                                                         caplog: pytest.LogCaptureFixture) -> None:
    cache = LidarCache(cache_dir)
    path = cache.path(SEQUENCE, 1)
    original = path.read_bytes()
    if damage == "truncated":
        path.write_bytes(original[:-160])  # still whole points: the old size check passed this
    elif damage == "other frame":
        shutil.copyfile(cache.path(SEQUENCE, 2), path)
    else:
        data = bytearray(original)
        data[:4] = np.float32(12.5).tobytes()
        path.write_bytes(bytes(data))
    points = cache.sweep(default_root(), SEQUENCE, 1)
    assert points.astype("<f4").tobytes() == original
    assert path.read_bytes() == original
    assert cache.simulated == 1 and cache.rejected == 1
    (message,) = _warnings(caplog)
    assert message.startswith(f"lidar cache: {path} does not match its manifest (")
    assert message.endswith("); re-simulating") and "\n" not in message
    if damage == "same size, other bytes":
        assert "(digest)" in message
    elif damage == "truncated":
        assert "(size)" in message
    # the re-simulated sweep is vouched for again: a fresh cache reads it
    again = LidarCache(cache_dir)
    assert again.sweep(default_root(), SEQUENCE, 1).tobytes() == points.tobytes() and again.simulated == 0


def test_a_missing_manifest_vouches_for_nothing(cache_dir: Path, pristine: Path,
                                                caplog: pytest.LogCaptureFixture) -> None:
    cache = LidarCache(cache_dir)
    cache.manifest_path(SEQUENCE).unlink()
    points = cache.sweep(default_root(), SEQUENCE, 0)
    assert points.astype("<f4").tobytes() == _original(pristine, 0) and cache.simulated == 1
    (message,) = _warnings(caplog)
    assert message == f"lidar cache: {cache.path(SEQUENCE, 0)} does not match its manifest (no entry); re-simulating"


def test_a_junk_manifest_is_ignored_without_a_traceback(cache_dir: Path, pristine: Path,
                                                        caplog: pytest.LogCaptureFixture) -> None:
    cache = LidarCache(cache_dir)
    cache.manifest_path(SEQUENCE).write_text("{this is not json\n[1, 2]\n{\"frame\": 0")  # torn last line too
    points = cache.sweep(default_root(), SEQUENCE, 0)
    assert points.astype("<f4").tobytes() == _original(pristine, 0) and cache.simulated == 1
    messages = _warnings(caplog)
    assert any("unreadable line(s)" in m for m in messages)
    assert any("(no entry); re-simulating" in m for m in messages)
    # the torn last line is cut off, the new entry appended on a line of its own and read back
    lines = cache.manifest_path(SEQUENCE).read_text().splitlines()
    assert lines[:2] == ["{this is not json", "[1, 2]"] and json.loads(lines[2])["frame"] == 0 and len(lines) == 3
    again = LidarCache(cache_dir)
    assert again.sweep(default_root(), SEQUENCE, 0).tobytes() == points.tobytes() and again.simulated == 0


def test_a_torn_entry_from_a_crashed_writer_is_cut_off(cache_dir: Path, caplog: pytest.LogCaptureFixture) -> None:
    cache = LidarCache(cache_dir)
    manifest = cache.manifest_path(SEQUENCE)
    whole = manifest.read_bytes()
    manifest.write_bytes(whole + b'{"bytes": 7968')  # a writer died mid-append
    cache.path(SEQUENCE, 2).unlink()
    cache.sweep(default_root(), SEQUENCE, 2)
    assert cache.simulated == 1 and not _warnings(caplog)
    assert manifest.read_bytes().startswith(whole) and manifest.read_bytes().endswith(b"}\n")
    assert all(json.loads(line) for line in manifest.read_text().splitlines())


def test_sweeps_of_other_inputs_are_re_simulated(cache_dir: Path, tmp_path: Path,
                                                 caplog: pytest.LogCaptureFixture) -> None:
    """Another tree with the same sequence number (here: one label line fewer) must not reuse the sweeps."""
    root = tmp_path / "kitti"
    for sub in ("label_02", "calib", "poses"):
        (root / "training" / sub).mkdir(parents=True)
        shutil.copy(default_root() / "training" / sub / "0000.txt", root / "training" / sub / "0000.txt")
    label = root / "training" / "label_02" / "0000.txt"
    label.write_text("".join(label.read_text().splitlines(keepends=True)[1:]))
    cache = LidarCache(cache_dir)
    points = cache.sweep(root, SEQUENCE, 0)
    assert cache.simulated == 1 and not _warnings(caplog)  # expected, so an info line only
    assert points.tobytes() == simulate_tracking_frame(root, SEQUENCE, 0).tobytes()
    # both trees' entries now live side by side; each tree reads its own sweep
    assert LidarCache(cache_dir).sweep(root, SEQUENCE, 0).tobytes() == points.tobytes()


def test_the_directory_key_follows_the_simulator_code(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    params = SimulatorParams()
    before = LidarCache(tmp_path, params).directory
    assert before.name == f"{params.settings_hash()}-{simulator.simulator_code_digest()[:12]}"
    monkeypatch.setattr(simulator, "simulator_code_digest", lambda: "0" * 64)
    after = LidarCache(tmp_path, params).directory
    assert after != before and after.name == f"{params.settings_hash()}-000000000000"
    assert params.settings_hash() == SimulatorParams().settings_hash()  # the settings half is unchanged


def test_the_code_digest_covers_the_simulators_imports_only() -> None:
    names = {p.relative_to(REPO_ROOT).as_posix() for p in simulator.simulator_modules()}
    for needed in ("framework/lidar/simulator.py", "framework/lidar/raycast.py", "framework/lidar/scene.py",
                   "framework/lidar/sensor.py", "framework/kitti/labels.py", "framework/kitti/calib.py",
                   "framework/kitti/poses.py", "framework/types.py"):
        assert needed in names
    assert "framework/lidar/render.py" not in names and "framework/lidar/validation.py" not in names
    assert "framework/runner.py" not in names


_WORKER = """
import sys
from framework.kitti.layout import default_root
from framework.lidar.cache import LidarCache
cache = LidarCache(sys.argv[1])
for frame in (0, 1, 2):
    cache.sweep(default_root(), 0, frame)
print(cache.simulated, cache.rejected)
"""


def test_two_processes_filling_one_cache_leave_every_sweep_vouched_for(tmp_path: Path, pristine: Path,
                                                                       caplog: pytest.LogCaptureFixture) -> None:
    workers = [subprocess.Popen([sys.executable, "-c", _WORKER, str(tmp_path)], cwd=REPO_ROOT,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    for worker in workers:
        out, err = worker.communicate(timeout=300)
        assert worker.returncode == 0, err
        assert out.split()[1] == "0", err  # no worker ever rejected the other's sweep
    cache = LidarCache(tmp_path)
    for frame in FRAMES:
        assert cache.sweep(default_root(), SEQUENCE, frame).astype("<f4").tobytes() == _original(pristine, frame)
    assert cache.simulated == 0 and not _warnings(caplog)
    for line in cache.manifest_path(SEQUENCE).read_text().splitlines():
        assert json.loads(line)["frame"] in FRAMES  # whole lines only, none interleaved
