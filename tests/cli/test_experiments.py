"""Experiment grids: paper-table rows, job counting, config-hash caching, kill -9 resume, the CI gap check."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from framework.config import CONF_DIR, REPO_ROOT, config_hash, register_configs
from framework.experiments import count_jobs, grid_runs, summary_markdown
from framework.plugins import build_registry
from framework.reports.paper_table import PAPER_N_GT, check_gaps
from framework.rows import CONF_ROW

ROWS = sorted(p.stem for p in CONF_ROW.glob("*.yaml"))


@pytest.fixture(scope="module")
def composer():
    register_configs(build_registry())
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        yield lambda overrides, **kwargs: compose("config", overrides=overrides, **kwargs)


@pytest.mark.parametrize("row", ROWS)
def test_each_row_equals_its_command_line(composer, row: str) -> None:
    """A row's YAML values and its equivalent command line must be the same run (same config and cache key;
    the same directory: tests/cli/test_variant.py)."""
    from framework.rows import read_row

    via_row = composer([f"+row={row}"])
    det, trk = via_row.detector.name, via_row.tracker.name
    via_cli = composer([f"detector={det}", f"tracker={trk}", *read_row(CONF_ROW / f"{row}.yaml").overrides])
    for key in ("detector", "tracker", "dataset", "eval"):
        assert OmegaConf.to_container(via_row[key], resolve=True) == OmegaConf.to_container(via_cli[key], resolve=True)
    assert config_hash(via_row) == config_hash(via_cli)


def test_every_paper_row_has_a_row_config() -> None:
    from framework.reports.paper_table import build_paper_table

    names = {OmegaConf.load(CONF_ROW / f"{r}.yaml").row.paper_row for r in ROWS}
    table = build_paper_table(Path("/nonexistent"))
    assert set(table["paper_row"]) <= names


def test_the_paper_table_grid_runs_every_row_on_the_test_and_the_training_scenes(composer) -> None:
    """Scenes 10–20 give each row its held-out threshold (framework/heldout.py); realsim rows stay out."""
    cfg = composer(["+experiment=paper_table"], return_hydra_config=True)
    params = cfg.hydra.sweeper.params
    assert params["dataset.scenes"] == "paper,train"
    assert params["+row"].startswith("glob(*,exclude=realsim-*)")
    train = composer(["+row=pointrcnn-wo_genuity", "dataset.scenes=train"])
    assert train.tracker.genuity is False and train.dataset.scenes == "train"


def _cutoff_rows() -> dict[str, list]:
    from framework.rows import row_configs

    blocks: dict[str, list] = {}
    for row in row_configs():
        if row.base:
            blocks.setdefault(row.block, []).append(row)
    return blocks


def test_a_tuned_cutoff_applies_to_every_row_of_its_block_and_says_so() -> None:
    """The same cutoff policy for every row of a block; a row that uses a cutoff names it."""
    from framework.config import merge_values
    from framework.rows import block_rows
    from framework.tune import TUNED, cutoff_settings, fmt_cutoff

    for block, cut_rows in _cutoff_rows().items():
        base = {r.name for r in block_rows(block)}
        assert {r.base for r in cut_rows} == base, f"block {block}: a tuned cutoff must cover every row"
        (value,) = {r.cutoff for r in cut_rows}
        for row in cut_rows:
            base_row = next(r for r in block_rows(block) if r.name == row.base)
            assert row.settings == merge_values(base_row.settings, cutoff_settings(base_row, value))
            assert row.paper_row.endswith(f", cutoff {fmt_cutoff(value)} ({TUNED})")
            assert (row.detector, row.tracker) == (base_row.detector, base_row.tracker)
    for name in ("pointrcnn-wo_genuity", "voxeljones-wo_genuity", "monogrnet-fusion_wo_genuity"):
        row = OmegaConf.load(CONF_ROW / f"{name}.yaml").row
        assert row.paper_row.endswith(", cutoff 0.15 (authors' note)"), name


def test_the_authors_cutoff_in_the_names_is_the_trackers_default(composer) -> None:
    from framework.tune import AUTHORS_CUTOFF

    assert composer(["+row=pointrcnn-wo_genuity"]).tracker.no_genuity_min_probability == AUTHORS_CUTOFF


def test_config_hash_ignores_where_and_how_a_run_is_shown(composer) -> None:
    base = config_hash(composer([]))
    assert config_hash(composer(["results_dir=elsewhere", "progress=false", "force=true"])) == base
    assert config_hash(composer(["tracker.genuity=false"])) != base
    assert config_hash(composer(["seed=1"])) != base


def test_count_jobs() -> None:
    pointrcnn = len([r for r in ROWS if r.startswith("pointrcnn-")])  # the paper's 4 and the tuned-cutoff rows
    assert count_jobs({"+row": "glob(pointrcnn-*)"}) == pointrcnn
    assert count_jobs({"+row": "glob(pointrcnn-*)", "dataset.scenes": "paper,train"}) == 2 * pointrcnn
    assert count_jobs({"+row": "glob(*)"}) == len(ROWS)
    assert count_jobs({"tracker.genuity": "true,false", "tracker.detectability": "true,false"}) == 4
    assert count_jobs({"seed": "range(3)"}) is None


#: Scene-to-scene spread of the constructed runs (MOTA points around each row's mean), one pattern per row so
#: that differences are noisy too; the patterns have mean 0.
JITTER = {"PointRCNN / PDFMHT": [1, -2, 3, -1, -4, 2, 5, 0, -3, -1],
          "PointRCNN / AB3DMOT": [0, -1, 2, 1, -3, 1, 3, -1, -1, -1],
          "PointRCNN / w/o Genuity": [-2, -1, 4, 0, -5, 3, 4, 1, -2, -2],
          "PointRCNN / w/o Detectability": [2, -2, 2, -1, -4, 3, 5, -1, -3, -1]}


def _metrics(row: str, mota: float) -> dict:
    """A run of the paper's ten scenes (n_gt 8307) whose per-scene MOTA is ``mota`` + the row's jitter."""
    from framework.evaluation.units import recombine

    n = np.array([830] * 9 + [837])
    per_scene = mota + 0.5 * np.array(JITTER[row], float)
    errors = np.round(n * (1 - per_scene / 100)).astype(int)
    units = {"sequence": list(range(10)), "first_frame": [0] * 10, "end_frame": [100] * 10, "n_gt": n.tolist(),
             "tp": (n - errors).tolist(), "fp": [0] * 10, "fn": errors.tolist(), "ids": [0] * 10}
    return {"per_scene": units, "mota": recombine(units, "mota"), "hota": float("nan")}


def _table(pdfmht: float, ab3dmot: float, no_genuity: float, no_detectability: float, n_gt: int = PAPER_N_GT):
    from framework.reports.paper_table import build_differences

    rows = [("PointRCNN / PDFMHT", pdfmht), ("PointRCNN / AB3DMOT", ab3dmot), ("PointRCNN / w/o Genuity", no_genuity),
            ("PointRCNN / w/o Detectability", no_detectability)]
    metrics = {r: _metrics(r, m) for r, m in rows if not np.isnan(m)}
    table = pd.DataFrame({"block": "pointrcnn", "paper_row": [r for r, _ in rows],
                          "paper_mota": [86.6, 82.5, 81.4, 86.4], "mota": [m for _, m in rows], "n_gt": n_gt})
    table.attrs["differences"] = build_differences(table, metrics).to_dict("records")
    return table


def test_gap_check_fails_only_on_contradicted_claims() -> None:
    """The paper's own values pass (detectability +0.2 is not significant); each reversed claim fails once."""
    assert check_gaps(_table(86.6, 82.5, 81.4, 86.4), "pointrcnn") == []
    assert check_gaps(_table(86.6, 86.0, 81.4, 86.4), "pointrcnn") == []  # AB3DMOT close: not significant, no failure
    assert len(check_gaps(_table(86.6, 89.0, 81.4, 86.4), "pointrcnn")) == 1  # AB3DMOT clearly better: contradicted
    assert len(check_gaps(_table(86.6, 82.5, 89.0, 86.4), "pointrcnn")) == 1  # genuity clearly hurts
    assert len(check_gaps(_table(86.6, 82.5, 81.4, 83.0), "pointrcnn")) == 1  # "no impact" of detectability: +3.6
    assert len(check_gaps(_table(86.6, 82.5, 81.4, 86.4, n_gt=8000), "pointrcnn")) == 4
    assert check_gaps(_table(86.6, float("nan"), 81.4, 86.4), "pointrcnn")  # a missing row fails
    no_claims = _table(86.6, 82.5, 81.4, 86.4)
    no_claims.attrs.clear()
    assert len(check_gaps(no_claims, "pointrcnn")) == 3  # without paired intervals nothing can pass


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
    # The smoke experiment's own scenes are its default: no variant (framework.config.baseline)
    good, bad = tmp_path / "runs" / "pointrcnn" / "none", tmp_path / "runs" / "pointrcnn" / "none-dataset.scenes=[99]"
    assert json.loads((good / "metrics.json").read_text())["n_gt"] == 210
    failure = json.loads((bad / "failed.json").read_text())["error"]
    assert "0099" in failure and "label" in failure
    assert "0099" in (bad / "run.log").read_text()
    assert not (bad / "metrics.json").exists()
    # the grid's summary: both of its runs, in job order, the failed one marked, printed and written
    summary = (tmp_path / "runs" / "summary.md").read_text()
    rows = summary.splitlines()[2:]
    assert len(rows) == 2 and summary in out
    assert rows[0].startswith("| pointrcnn/none | `") and rows[0].endswith(" | 210 |")
    assert "FAILED" in rows[1] and "dataset.scenes=[99]" in rows[1]


def test_summary_lists_exactly_the_grids_runs(tmp_path: Path) -> None:
    """Markers name each job's run directory; a run outside the grid (no marker) is not in its table."""
    marks = tmp_path / ".progress"
    marks.mkdir()
    for num, (name, mota) in enumerate([("a", 80.25), ("b", 61.0)]):
        run = tmp_path / "pointrcnn" / name
        run.mkdir(parents=True)
        (run / "metrics.json").write_text(json.dumps({"detector": "pointrcnn", "tracker": name, "mota": mota,
                                                      "hota": 70.0, "idf1": 75.0, "clear_id_switches": 3 + num,
                                                      "n_gt": 100}))
        (marks / str(num)).write_text(json.dumps({"dir": str(run), "overrides": f"tracker={name}"}))
    (tmp_path / "pointrcnn" / "c").mkdir()
    (tmp_path / "pointrcnn" / "c" / "metrics.json").write_text("{}")
    table = summary_markdown(grid_runs(tmp_path)).splitlines()
    assert table[2:] == ["| pointrcnn/a | `tracker=a` | 80.2 | 70.0 | 75.0 | 3 | 100 |",
                         "| pointrcnn/b | `tracker=b` | 61.0 | 70.0 | 75.0 | 4 | 100 |"]
