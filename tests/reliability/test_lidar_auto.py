"""``dataset.lidar=auto`` decides per scene, and ``real`` fails before any work (issue 13).

A partial velodyne download must neither break a run that needs no lidar nor pass for real sweeps:
a sequence gets real sweeps only if its folder has a sweep for every frame of its scenes, else the
simulator (when lidar is needed) or none. The trees are small copies of sequence 0 of the embedded
KITTI data with fake "real" sweeps (any float32 N×4 file is a valid sweep).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from framework.errors import InputError
from framework.kitti.layout import default_root
from framework.lidar.simulator import simulate_tracking_frame
from framework.lidar.sources import REAL_PROVENANCE, AutoLidar, source_for, velodyne_coverage

SCENE = (0, 0, 3)


def _tree(tmp_path: Path, frames: tuple[int, ...], sequences: tuple[int, ...] = (0,)) -> Path:
    """A tree with the label/calib/pose files of ``sequences`` and fake sweeps for ``frames`` of sequence 0."""
    root = tmp_path / "kitti"
    for sub in ("label_02", "calib", "poses"):
        (root / "training" / sub).mkdir(parents=True, exist_ok=True)
        for sequence in sequences:
            name = f"{sequence:04d}.txt"
            shutil.copy(default_root() / "training" / sub / name, root / "training" / sub / name)
    folder = root / "training" / "velodyne" / "0000"
    folder.mkdir(parents=True)
    for frame in frames:
        _points(frame).tofile(folder / f"{frame:06d}.bin")
    return root


def _points(frame: int) -> np.ndarray:
    return np.arange(40, dtype=np.float32).reshape(10, 4) + frame


def test_auto_uses_real_sweeps_when_every_frame_of_the_scene_has_one(tmp_path: Path) -> None:
    root = _tree(tmp_path, (0, 1, 2))
    source = source_for("auto", root, tmp_path / "cache", needed=True, scenes=[SCENE])
    assert source.kind(0) == "real" and not source.is_stand_in and not source.is_stand_in_for(0)
    assert source.summary() == {"0000": REAL_PROVENANCE}
    np.testing.assert_array_equal(source.sweep(0, 2), _points(2))
    assert not (tmp_path / "cache").exists()
    # nothing needs lidar: no sweep is read, complete or not (the embedded scene 0 would be decompressed for nothing)
    unneeded = source_for("auto", root, tmp_path / "cache", needed=False, scenes=[SCENE])
    assert unneeded.kind(0) == "none" and unneeded.sweep(0, 2) is None


def test_auto_simulates_a_partly_downloaded_scene_when_lidar_is_needed(tmp_path: Path) -> None:
    root = _tree(tmp_path, (0, 2))
    source = source_for("auto", root, tmp_path / "cache", needed=True, scenes=[SCENE])
    assert source.kind(0) == "simulated" and source.is_stand_in and source.is_stand_in_for(0)
    assert source.summary()["0000"] == ("simulated [STAND-IN]: PersistBench HDL-64E simulator, seed 0 "
                                        "(training/velodyne/0000 has 2 of 3 sweeps of frames 0–2)")
    sweep = source.sweep(0, 0)
    assert len(sweep) > 10_000  # simulated, not the fake real file of frame 0
    assert sweep.tobytes() == simulate_tracking_frame(default_root(), 0, 0).tobytes()


def test_auto_gives_no_lidar_for_a_partial_scene_when_nothing_needs_it(tmp_path: Path) -> None:
    root = _tree(tmp_path, (0, 1))
    source = source_for("auto", root, tmp_path / "cache", needed=False, scenes=[SCENE])
    assert source.kind(0) == "none" and not source.is_stand_in and not source.is_stand_in_for(0)
    assert source.sweep(0, 0) is None
    assert source.summary()["0000"].startswith("none (nothing needs lidar")


def test_auto_only_looks_at_the_frames_of_the_scenes(tmp_path: Path) -> None:
    root = _tree(tmp_path, (1, 2))  # frame 0 missing, like the gap before scene 1's frame 181
    assert source_for("auto", root, tmp_path, needed=True, scenes=[(0, 1, 3)]).kind(0) == "real"
    assert source_for("auto", root, tmp_path, needed=True, scenes=[(0, 0, 3)]).kind(0) == "simulated"
    # two scenes of one sequence: real only if both are complete
    assert source_for("auto", root, tmp_path, needed=True, scenes=[(0, 1, 2), (0, 2, 3)]).kind(0) == "real"
    assert source_for("auto", root, tmp_path, needed=True, scenes=[(0, 0, 1), (0, 2, 3)]).kind(0) == "simulated"


def test_auto_treats_a_truncated_sweep_as_missing(tmp_path: Path) -> None:
    root = _tree(tmp_path, (0, 1, 2))
    path = root / "training" / "velodyne" / "0000" / "000001.bin"
    path.write_bytes(path.read_bytes()[:-3])
    coverage = velodyne_coverage(root, 0, 0, 3)
    assert coverage.found == 2 and coverage.first_bad == path and "157 bytes" in coverage.bad_reason
    assert source_for("auto", root, tmp_path, needed=False, scenes=[SCENE]).kind(0) == "none"


def test_auto_decides_each_sequence_on_its_own(tmp_path: Path) -> None:
    root = _tree(tmp_path, (0, 1, 2), sequences=(0, 1))
    source = source_for("auto", root, tmp_path / "cache", needed=True, scenes=[SCENE, (1, 0, 2)])
    assert isinstance(source, AutoLidar)
    assert source.kind(0) == "real" and source.kind(1) == "simulated"
    assert source.is_stand_in  # some scene is simulated: the run is marked
    assert not source.is_stand_in_for(0) and source.is_stand_in_for(1)
    summary = source.summary()
    assert summary["0000"] == REAL_PROVENANCE
    assert summary["0001"].startswith("simulated [STAND-IN]") and "no training/velodyne/0001 folder" in summary["0001"]
    with pytest.raises(ValueError, match=r"sequence 0005 is not one of the run's scenes \(0000, 0001\)"):
        source.sweep(5, 0)


def test_auto_needs_the_scenes(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="scenes"):
        source_for("auto", tmp_path, tmp_path)


def test_real_without_the_folder_fails_before_any_work_with_one_line(tmp_path: Path) -> None:
    root = _tree(tmp_path, ())
    shutil.rmtree(root / "training" / "velodyne")
    folder = root / "training" / "velodyne" / "0003"
    with pytest.raises(InputError) as err:
        source_for("real", root, tmp_path, scenes=[(3, 0, 144)])
    assert str(err.value) == (f"{folder}: dataset.lidar=real needs a sweep for every frame of scene 3 "
                              "(frames 0–143); 0 found — use dataset.lidar=auto or simulated")


def test_real_with_a_missing_sweep_names_the_first_one(tmp_path: Path) -> None:
    root = _tree(tmp_path, (0, 2))
    with pytest.raises(InputError) as err:
        source_for("real", root, tmp_path, scenes=[SCENE])
    message = str(err.value)
    assert message.startswith(f"{root / 'training' / 'velodyne' / '0000' / '000001.bin'}: dataset.lidar=real ")
    assert "2 of 3 found, this one is missing" in message and "\n" not in message


def test_real_with_every_sweep_reads_them_and_summarises_per_scene(tmp_path: Path) -> None:
    root = _tree(tmp_path, (0, 1, 2))
    source = source_for("real", root, tmp_path, scenes=[SCENE])
    assert source.kind(0) == "real" and source.summary() == {"0000": REAL_PROVENANCE}
    np.testing.assert_array_equal(source.sweep(0, 1), _points(1))


def test_simulated_and_none_summaries(tmp_path: Path) -> None:
    simulated = source_for("simulated", default_root(), tmp_path, scenes=[SCENE])
    assert simulated.is_stand_in and simulated.is_stand_in_for(0) and simulated.kind(0) == "simulated"
    assert simulated.summary() == {"0000": "simulated [STAND-IN]: PersistBench HDL-64E simulator, seed 0"}
    none = source_for("none", default_root(), tmp_path, scenes=[SCENE])
    assert none.kind(0) == "none" and not none.is_stand_in_for(0) and none.summary() == {"0000": "none"}
