"""Experiment grids: paper-table rows, job counting, config-hash caching, kill -9 resume, the CI gap check."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from framework.config import CONF_DIR, REPO_ROOT, config_hash, register_configs
from framework.experiments import CONF_ROW, count_jobs
from framework.plugins import build_registry
from framework.reports.paper_table import PAPER_N_GT, check_gaps

ROWS = sorted(p.stem for p in CONF_ROW.glob("*.yaml"))


@pytest.fixture(scope="module")
def composer():
    register_configs(build_registry())
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        yield lambda overrides, **kwargs: compose("config", overrides=overrides, **kwargs)


@pytest.mark.parametrize("row", ROWS)
def test_each_row_equals_its_command_line(composer, row: str) -> None:
    """A row's YAML values and its ``row.overrides`` must be the same run (same cache key and directory)."""
    via_row = composer([f"+row={row}"])
    det, trk = via_row.detector.name, via_row.tracker.name
    via_cli = composer([f"detector={det}", f"tracker={trk}", *via_row.row.overrides])
    for key in ("detector", "tracker", "dataset", "eval"):
        assert OmegaConf.to_container(via_row[key], resolve=True) == OmegaConf.to_container(via_cli[key], resolve=True)
    assert config_hash(via_row) == config_hash(via_cli)


def test_every_paper_row_has_a_row_config() -> None:
    from framework.reports.paper_table import build_paper_table

    names = {OmegaConf.load(CONF_ROW / f"{r}.yaml").row.paper_row for r in ROWS}
    table = build_paper_table(Path("/nonexistent"))
    assert set(table["paper_row"]) <= names


def test_config_hash_ignores_where_and_how_a_run_is_shown(composer) -> None:
    base = config_hash(composer([]))
    assert config_hash(composer(["results_dir=elsewhere", "progress=false", "force=true"])) == base
    assert config_hash(composer(["tracker.genuity=false"])) != base
    assert config_hash(composer(["seed=1"])) != base


def test_count_jobs() -> None:
    assert count_jobs({"+row": "glob(pointrcnn-*)"}) == 4
    assert count_jobs({"+row": "glob(*)"}) == len(ROWS)
    assert count_jobs({"tracker.genuity": "true,false", "tracker.detectability": "true,false"}) == 4
    assert count_jobs({"seed": "range(3)"}) is None


def _table(pdfmht: float, ab3dmot: float, no_genuity: float, no_detectability: float, n_gt: int = PAPER_N_GT):
    rows = [("PointRCNN / PDFMHT", pdfmht), ("PointRCNN / AB3DMOT", ab3dmot), ("PointRCNN / w/o Genuity", no_genuity),
            ("PointRCNN / w/o Detectability", no_detectability)]
    return pd.DataFrame({"block": "pointrcnn", "paper_row": [r for r, _ in rows], "mota": [m for _, m in rows],
                         "n_gt": n_gt})


def test_gap_check_passes_the_paper_and_fails_broken_gaps() -> None:
    assert check_gaps(_table(86.6, 82.5, 81.4, 86.4), "pointrcnn") == []
    assert len(check_gaps(_table(86.6, 85.5, 81.4, 86.4), "pointrcnn")) == 1  # AB3DMOT too close
    assert len(check_gaps(_table(86.6, 82.5, 85.0, 86.4), "pointrcnn")) == 1  # genuity no longer helps
    assert len(check_gaps(_table(86.6, 82.5, 81.4, 84.0), "pointrcnn")) == 1  # detectability gap too large
    assert len(check_gaps(_table(86.6, 82.5, 81.4, 86.4, n_gt=8000), "pointrcnn")) == 4
    assert check_gaps(_table(86.6, float("nan"), 81.4, 86.4), "pointrcnn")  # a missing row fails


def _smoke(results: Path, *extra: str) -> subprocess.Popen:
    cmd = [sys.executable, "run.py", "+experiment=smoke", "tracker=pdfmht,ab3dmot,none", f"results_dir={results}",
           "progress=false", *extra]
    return subprocess.Popen(cmd, cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True, env={**os.environ, "MPLBACKEND": "Agg"})


def test_kill_minus_9_then_rerun_completes_without_redoing_or_duplicating(tmp_path: Path) -> None:
    """Kill a 3-run grid after its first run finished; the same command then does exactly the rest."""
    proc = _smoke(tmp_path)
    runs = tmp_path / "runs" / "pointrcnn"
    deadline = time.time() + 120
    while time.time() < deadline and not list(runs.glob("*/metrics.json")):
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    finished = {p: p.stat().st_mtime_ns for p in runs.glob("*/metrics.json")}
    assert 1 <= len(finished) < 3, "the kill must land mid-grid for this test to mean anything"

    rerun = _smoke(tmp_path)
    out, _ = rerun.communicate(timeout=300)
    assert rerun.returncode == 0, out
    assert out.count(": cached (same config, code and inputs") == len(finished)
    after = sorted(runs.glob("*/metrics.json"))
    assert [p.parent.name for p in after] == ["ab3dmot", "none", "pdfmht"]  # nothing missing, nothing doubled
    for path, mtime in finished.items():
        assert path.stat().st_mtime_ns == mtime  # finished runs were not redone
    for path in after:
        assert json.loads(path.read_text())["n_gt"] > 0


def test_submitit_local_launcher_runs_the_smoke_grid(tmp_path: Path) -> None:
    """The cluster path (hydra-submitit-launcher) end to end on this machine, through submitit's local executor."""
    proc = _smoke(tmp_path, "hydra/launcher=submitit_local", "hydra.launcher.timeout_min=5", "tracker=pdfmht,none")
    out, _ = proc.communicate(timeout=300)
    assert proc.returncode == 0, out
    assert sorted(p.parent.name for p in (tmp_path / "runs" / "pointrcnn").glob("*/metrics.json")) == ["none", "pdfmht"]


def test_slurm_preset_composes(composer) -> None:
    cfg = composer(["hydra/launcher=persistbench_slurm"], return_hydra_config=True)
    assert cfg.hydra.launcher._target_.endswith("SlurmLauncher")
    assert cfg.hydra.launcher.cpus_per_task == 2


def test_count_jobs_reads_list_choices() -> None:
    assert count_jobs({"dataset.scenes": '["0:100-153"],[99]'}) == 2
    assert count_jobs({"dataset.scenes": "[1,2],[3,4],[5]"}) == 3


def test_a_failing_run_does_not_stop_or_spoil_the_grid(tmp_path: Path) -> None:
    """Scene 99 does not exist: that run fails into its log and failed.json, the other run finishes, exit 1."""
    proc = _smoke(tmp_path, 'dataset.scenes=["0:100-153"],[99]', "tracker=none")
    out, _ = proc.communicate(timeout=300)
    assert proc.returncode == 1, out
    assert "run 2 of 2 done" in out and "1 failed run(s)" in out
    good, bad = tmp_path / "runs" / "pointrcnn" / "none-dataset.scenes=['0:100-153']", \
        tmp_path / "runs" / "pointrcnn" / "none-dataset.scenes=[99]"
    assert json.loads((good / "metrics.json").read_text())["n_gt"] == 210
    failure = json.loads((bad / "failed.json").read_text())["error"]
    assert "0099" in failure and "label" in failure
    assert "0099" in (bad / "run.log").read_text()
    assert not (bad / "metrics.json").exists()
