"""The command line on bad input: one line on stderr naming the file, the line and what was expected."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
DATA = REPO / "data" / "kitti"


def run_cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "MPLBACKEND": "Agg", "HYDRA_FULL_ERROR": "0"}
    return subprocess.run([sys.executable, str(REPO / "run.py"), *args, "progress=false",
                           f"hydra.run.dir={cwd / 'run'}"], capture_output=True, text=True, cwd=cwd, env=env,
                          timeout=300)


def error_line(result: subprocess.CompletedProcess) -> str:
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode == 2, result.stderr
    assert len(lines) == 1, result.stderr
    return lines[0]


@pytest.fixture(scope="module")
def kitti_copy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of sequence 0000 of the embedded tree, to break in each test."""
    root = tmp_path_factory.mktemp("kitti")
    for sub in ("training/label_02", "training/calib", "training/poses", "detections/pointrcnn"):
        (root / sub).mkdir(parents=True)
        shutil.copy(DATA / sub / "0000.txt", root / sub / "0000.txt")
    return root


def broken_copy(kitti_copy: Path, tmp_path: Path, relative: str, line: int, replacement: str | None) -> Path:
    root = tmp_path / "kitti"
    shutil.copytree(kitti_copy, root)
    target = root / relative
    if replacement is None:
        target.unlink()
    else:
        lines = target.read_text().splitlines()
        lines[line - 1] = replacement
        target.write_text("\n".join(lines) + "\n")
    return root


def test_cli_unknown_detector_lists_available_plugins(tmp_path: Path) -> None:
    line = error_line(run_cli("detector=pointrcn", cwd=tmp_path))
    assert "unknown detector 'pointrcn'" in line and "pointrcnn" in line


def test_cli_wrong_dataset_root_says_what_a_tree_looks_like(tmp_path: Path) -> None:
    line = error_line(run_cli(f"dataset.root={tmp_path / 'nowhere'}", cwd=tmp_path))
    assert "nowhere" in line and "label_02" in line


def test_cli_malformed_detection_line_names_file_and_line(kitti_copy: Path, tmp_path: Path) -> None:
    root = broken_copy(kitti_copy, tmp_path, "detections/pointrcnn/0000.txt", 7, "0,2,298.3,165.1,458.2")
    line = error_line(run_cli(f"dataset.root={root}", "dataset.scenes=[0]", cwd=tmp_path))
    assert "pointrcnn/0000.txt:7:" in line and "expected" in line


def test_cli_nan_in_detection_names_file_and_line(kitti_copy: Path, tmp_path: Path) -> None:
    bad = "0,2,298.3125,165.1800,458.2292,293.4391,nan,1.9605,1.8137,4.7549,-4.5720,1.8435,13.5308,-2.1125,-1.7867"
    root = broken_copy(kitti_copy, tmp_path, "detections/pointrcnn/0000.txt", 3, bad)
    line = error_line(run_cli(f"dataset.root={root}", "dataset.scenes=[0]", cwd=tmp_path))
    assert "pointrcnn/0000.txt:3:" in line and "finite" in line


def test_cli_missing_label_file_names_it(kitti_copy: Path, tmp_path: Path) -> None:
    root = broken_copy(kitti_copy, tmp_path, "training/label_02/0000.txt", 0, None)
    line = error_line(run_cli(f"dataset.root={root}", "dataset.scenes=[0]", cwd=tmp_path))
    assert "0000" in line


def test_cli_malformed_label_line_names_file_and_line(kitti_copy: Path, tmp_path: Path) -> None:
    root = broken_copy(kitti_copy, tmp_path, "training/label_02/0000.txt", 12, "0 1 Car 0 0")
    line = error_line(run_cli(f"dataset.root={root}", "dataset.scenes=[0]", cwd=tmp_path))
    assert "label_02/0000.txt:12:" in line and "expected 17" in line


def test_cli_runs_one_short_scene_and_writes_every_output(tmp_path: Path) -> None:
    result = run_cli("tracker=ab3dmot", 'dataset.scenes=["0:0-40"]', cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    out = tmp_path / "run"
    for name in ("metrics.json", "curves.csv", "prediction_curves.csv", "four_panel.png", "estimates/0000.txt",
                 "predictions/0000.txt", ".hydra/config.yaml"):
        assert (out / name).is_file(), name
    assert "MOTA" in result.stdout


def test_rescoring_a_run_from_its_files_gives_the_stored_metrics(tmp_path: Path) -> None:
    result = run_cli("tracker=pdfmht", 'dataset.scenes=["0:0-40"]', cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    rescore = subprocess.run([sys.executable, "-m", "framework.evaluation", str(tmp_path / "run"), "--check"],
                             capture_output=True, text=True, cwd=REPO, timeout=300)
    assert rescore.returncode == 0, rescore.stderr
    assert "mota" in rescore.stdout
