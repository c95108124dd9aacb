"""A misspelt key: one line with "did you mean ...", and no "+" advice unless the key belongs in a free mapping."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from framework.config import REPO_ROOT


def _run(*args: str, tmp_path: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "MPLBACKEND": "Agg", "HYDRA_FULL_ERROR": "0"}
    return subprocess.run([sys.executable, "run.py", *args, "progress=false", f"results_dir={tmp_path}"],
                          cwd=REPO_ROOT, capture_output=True, text=True, timeout=120, env=env)


@pytest.mark.parametrize(("args", "line"), [
    (["tracker.genuty=false"], "error: unknown key tracker.genuty; did you mean tracker.genuity?"),
    (["tracker=ab3dmot", "tracker.min_hit=2"], "error: unknown key tracker.min_hit; did you mean tracker.min_hits?"),
    (["dataset.scens=paper"], "error: unknown key dataset.scens; did you mean dataset.scenes?"),
    (["progres=false"], "error: unknown key progres; did you mean progress?"),
    (["tracker=none", "tracker.zzzzqq=1"],
     "error: unknown key tracker.zzzzqq; `python run.py tracker=none --cfg job` lists the keys"),
    (["detector=fusion", "detector.camera_params.min_probabilty=0.5"],
     "error: unknown key detector.camera_params.min_probabilty; did you mean "
     "+detector.camera_params.min_probability=0.5? (detector.camera_params holds another plugin's keys: "
     "a new one is added with a +)"),
    (["+tracker.genuity=false"], "error: tracker.genuity exists already: set it without the +, tracker.genuity=false"),
])
def test_a_misspelt_key_is_one_line_with_the_right_fix(args: list[str], line: str, tmp_path: Path) -> None:
    proc = _run(*args, tmp_path=tmp_path)
    assert proc.returncode == 2 and proc.stderr.strip() == line, proc.stderr
    if "camera_params" not in line:
        assert "+" not in line.replace("+,", "") or "exists already" in line


@pytest.mark.parametrize("args", [["+experiment=smoke"], ["+row=pointrcnn-wo_genuity"],
                                  ["detector=fusion", "+detector.camera_params.min_probability=0.65"]])
def test_legitimate_plus_overrides_still_compose(args: list[str], tmp_path: Path) -> None:
    proc = _run("--cfg", "job", *args, tmp_path=tmp_path)
    assert proc.returncode == 0, proc.stderr
