"""``python run.py mode=check``: a user's KITTI tree validated with the runner's own parsers."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from framework.config import REPO_ROOT
from framework.kitti.layout import default_root
from framework.tree_check import check_tree


@pytest.fixture()
def tree(tmp_path: Path) -> Path:
    """A copy of three sequences of the embedded tree, with their detections."""
    src, dst = default_root(), tmp_path / "kitti"
    for folder in ("label_02", "calib", "poses"):
        (dst / "training" / folder).mkdir(parents=True)
        for seq in (0, 1, 2):
            shutil.copy(src / "training" / folder / f"{seq:04d}.txt", dst / "training" / folder)
    for name in ("pointrcnn", "rrc_2d_car"):
        (dst / "detections" / name).mkdir(parents=True)
        for seq in (0, 1, 2):
            shutil.copy(src / "detections" / name / f"{seq:04d}.txt", dst / "detections" / name)
    return dst


def test_a_clean_tree_passes(tree: Path) -> None:
    report = check_tree(tree)
    assert report.ok, report.errors
    assert list(report.table["sequence"]) == ["0000", "0001", "0002"]
    assert report.table.loc[0, "labels"] == "154 frames"


def test_each_kind_of_problem_is_named_with_its_file(tree: Path) -> None:
    labels = tree / "training" / "label_02" / "0001.txt"
    lines = labels.read_text().splitlines()
    fields = lines[4].split(" ")
    fields[6] = "abc"  # the 2-D box's left edge
    lines[4] = " ".join(fields)
    labels.write_text("\n".join(lines) + "\n")
    (tree / "training" / "poses" / "0002.txt").write_text("1 0 0\n")
    (tree / "training" / "calib" / "0000.txt").unlink()
    velodyne = tree / "training" / "velodyne" / "0000"
    velodyne.mkdir(parents=True)
    np.zeros(8, np.float32).tofile(velodyne / "000000.bin")
    np.zeros(7, np.float32).tofile(velodyne / "000001.bin")  # 28 bytes: not whole points
    report = check_tree(tree)
    text = "\n".join(report.errors)
    assert not report.ok
    assert "label_02/0001.txt:5:" in text  # the malformed label line, by file and line
    assert "poses/0002.txt:1: expected 12" in text
    assert "calib/0000.txt: calibration file not found" in text
    assert "000001.bin" in text and "28 bytes" in text
    assert report.table.loc[0, "velodyne"] == "2 sweeps, 1 MALFORMED"


def test_cli_prints_the_table_and_exits_1_on_a_problem(tree: Path) -> None:
    (tree / "detections" / "pointrcnn" / "0002.txt").write_text("not,a,detection\n")
    proc = subprocess.run([sys.executable, "run.py", "mode=check", f"dataset.root={tree}"], cwd=REPO_ROOT,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "det: pointrcnn" in proc.stdout and "check FAILED" in proc.stdout
    assert "pointrcnn/0002.txt" in proc.stdout
