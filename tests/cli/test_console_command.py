"""``persistbench ...`` is ``python run.py ...``, from any working directory; results go to ./results there."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from framework.config import REPO_ROOT

COMMAND = shutil.which("persistbench", path=str(Path(sys.executable).parent)) or shutil.which("persistbench")
pytestmark = pytest.mark.skipif(COMMAND is None, reason="the persistbench command is not installed: "
                                "pip install -e . (again, after pyproject.toml gained [project.scripts])")
ENV = {**os.environ, "MPLBACKEND": "Agg"}


def test_help_is_the_same_page_as_run_py(tmp_path: Path) -> None:
    ours = subprocess.run([COMMAND, "--help"], cwd=tmp_path, capture_output=True, text=True, timeout=120, env=ENV)
    theirs = subprocess.run([sys.executable, "run.py", "--help"], cwd=REPO_ROOT, capture_output=True, text=True,
                            timeout=120, env=ENV)
    assert ours.returncode == 0 and ours.stdout == theirs.stdout and ours.stdout.startswith("PersistBench:")


def test_a_tiny_run_from_another_directory_writes_into_its_results_folder(tmp_path: Path) -> None:
    args = ["tracker=none", "dataset.scenes=[0]", "progress=false"]
    proc = subprocess.run([COMMAND, *args], cwd=tmp_path, capture_output=True, text=True, timeout=600, env=ENV)
    assert proc.returncode == 0, proc.stderr
    run_dir = tmp_path / "results" / "runs" / "pointrcnn" / "none-dataset.scenes=[0]"
    ours = json.loads((run_dir / "metrics.json").read_text())
    assert (run_dir / "run.log").is_file()  # Hydra's job name is run, as for python run.py
    other = tmp_path / "via_run_py"
    proc = subprocess.run([sys.executable, str(REPO_ROOT / "run.py"), *args, f"results_dir={other}"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=600, env=ENV)
    assert proc.returncode == 0, proc.stderr
    theirs = json.loads((other / "runs" / "pointrcnn" / "none-dataset.scenes=[0]" / "metrics.json").read_text())
    assert ours["mota"] == theirs["mota"] and ours["hota"] == theirs["hota"]
