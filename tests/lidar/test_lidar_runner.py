"""Lidar as a run input: real sweeps from a KITTI tree, simulated stand-ins, and their labelling."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import pytest

from framework.errors import InputError
from framework.evaluation.prepare import EvalParams
from framework.kitti.layout import default_root
from framework.lidar.simulator import SimulatorParams, simulate_tracking_frame
from framework.reports.tables import build_table, collect_runs
from framework.runner import RunSettings, run

SCENE = ["0:0-6"]


def settings(tmp_path: Path, root: Path, lidar: str, visibility: str = "lidar") -> RunSettings:
    return RunSettings(detector={"name": "pointrcnn", "path": str(default_root() / "detections" / "pointrcnn")},
                       tracker={"name": "pdfmht", "visibility": visibility}, dataset_root=root, scenes=SCENE,
                       eval=EvalParams(), output_dir=tmp_path / "run", progress=False, lidar=lidar,
                       lidar_cache=tmp_path / "cache")


@pytest.fixture(scope="module")
def tree_with_velodyne(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Sequence 0000 as a KITTI tree with velodyne files (simulated sweeps stored as if they were real)."""
    root = tmp_path_factory.mktemp("kitti")
    for sub in ("label_02", "calib", "poses"):
        (root / "training" / sub).mkdir(parents=True)
        shutil.copy(default_root() / "training" / sub / "0000.txt", root / "training" / sub / "0000.txt")
    velodyne = root / "training" / "velodyne" / "0000"
    velodyne.mkdir(parents=True)
    for frame in range(6):
        simulate_tracking_frame(default_root(), 0, frame, SimulatorParams()).tofile(velodyne / f"{frame:06d}.bin")
    return root


def test_simulated_lidar_runs_and_is_labelled_a_stand_in_everywhere(tmp_path: Path) -> None:
    metrics = run(settings(tmp_path, default_root(), "simulated"))
    assert "lidar" in metrics["data"]["stand_ins"]
    assert "STAND-IN" in metrics["data"]["lidar"]
    table = build_table(collect_runs(tmp_path), tmp_path)
    assert "stand-ins: lidar" in table.loc[0, "data"] and "STAND-IN" in table.loc[0, "data"]
    assert len(list((tmp_path / "cache").rglob("*.bin"))) == 6


def test_real_lidar_is_read_from_the_tree_and_gives_the_same_result_as_the_same_sweeps_simulated(
        tree_with_velodyne: Path, tmp_path: Path) -> None:
    real = run(settings(tmp_path / "a", tree_with_velodyne, "real"))
    simulated = run(settings(tmp_path / "b", default_root(), "simulated"))
    assert real["data"]["stand_ins"] == [] and real["data"]["lidar"].startswith("real")
    assert real["mota"] == simulated["mota"] and real["hota"] == simulated["hota"]


def test_real_lidar_missing_from_the_tree_names_the_folder_before_any_work(tmp_path: Path) -> None:
    """The embedded tree has real sweeps for scene 0 only: scene 3 with dataset.lidar=real is refused."""
    with pytest.raises(InputError, match=r"velodyne.0003: dataset\.lidar=real needs a sweep for every frame"):
        run(dataclasses.replace(settings(tmp_path, default_root(), "real"), scenes=["3:0-6"]))


def test_an_unknown_lidar_source_is_a_config_error_naming_the_key(tmp_path: Path) -> None:
    from framework.errors import ConfigError
    from framework.runner import plan_run

    with pytest.raises(ConfigError, match=r"^dataset.lidar must be auto, real, simulated or none; got 'lidr'$"):
        plan_run(settings(tmp_path, default_root(), "lidr"))
