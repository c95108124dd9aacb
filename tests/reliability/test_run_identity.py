"""Run identity and the cache: runs on different inputs never share a directory, and ``cached`` means
"the current code and inputs would give these numbers" (issue 13, items 1–3).

Every situation is made in a temporary copy; runs use the first 40 frames of scene 0 so that each
CLI call takes a few seconds.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
DATA = REPO / "data" / "kitti"
SCENES = 'dataset.scenes=["3:0-40"]'  # 108 labelled car rows (scene 0 has no car before frame 109)


def run_cli(*args: str, cwd: Path, check: bool = True) -> subprocess.CompletedProcess:
    env = {**os.environ, "MPLBACKEND": "Agg", "HYDRA_FULL_ERROR": "0"}
    result = subprocess.run([sys.executable, str(REPO / "run.py"), *args, "progress=false"], capture_output=True,
                            text=True, cwd=cwd, env=env, timeout=600)
    if check:
        assert result.returncode == 0, result.stderr
    return result


def run_dir_of(result: subprocess.CompletedProcess) -> Path:
    summary = next(line for line in reversed(result.stdout.splitlines()) if "-> " in line)  # per-scene table after it
    return Path(summary.rsplit("-> ", 1)[1])


def mota_of(result: subprocess.CompletedProcess) -> float:
    return float(re.search(r"MOTA (-?[0-9.]+)", result.stdout).group(1))


def edit_first_score(path: Path) -> None:
    """Change the score of the first detection of a PointRCNN csv (AB3DMOT format, score in column 7)."""
    lines = path.read_text().splitlines()
    cells = lines[0].split(",")
    cells[6] = str(float(cells[6]) - 5.0)
    lines[0] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture(scope="module")
def default_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, subprocess.CompletedProcess]:
    """The default run (embedded data) in its own results folder."""
    work = tmp_path_factory.mktemp("default")
    return work, run_cli(SCENES, f"results_dir={work / 'results'}", cwd=work)


def test_user_detection_path_gets_its_own_directory_provenance_and_no_paper_value(
        default_run: tuple[Path, subprocess.CompletedProcess], tmp_path: Path) -> None:
    work, first = default_run
    dets = tmp_path / "my_dets"
    shutil.copytree(DATA / "detections" / "pointrcnn", dets)
    edit_first_score(dets / "0003.txt")
    user = run_cli(SCENES, f"results_dir={work / 'results'}", f"detector.path={dets}", cwd=work)
    assert "cached" not in user.stdout
    default_dir, user_dir = run_dir_of(first), run_dir_of(user)
    assert user_dir != default_dir and "inputs=" in user_dir.name
    metrics = json.loads((user_dir / "metrics.json").read_text())
    assert str(dets) in metrics["data"]["detections"] and metrics["data"]["embedded"] is False
    assert json.loads((default_dir / "metrics.json").read_text())["data"]["embedded"] is True
    again = run_cli(SCENES, f"results_dir={work / 'results'}", cwd=work)
    assert "cached" in again.stdout and mota_of(again) == mota_of(first)

    from framework.reports.tables import build_table, collect_runs

    table = build_table(collect_runs(work / "results"), work / "results")
    assert table["embedded"].tolist().count(False) >= 1  # the user run is marked, the default one is not
    assert table[~table["embedded"]]["data"].str.contains("NOT the embedded data").all()


def test_a_multirun_over_two_paths_keeps_two_results_and_reruns_neither(tmp_path: Path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    shutil.copytree(DATA / "detections" / "pointrcnn", a)
    shutil.copytree(DATA / "detections" / "pointrcnn", b)
    edit_first_score(b / "0003.txt")
    args = ("-m", SCENES, f"results_dir={tmp_path / 'results'}", f"detector.path={a},{b}", "tracker=none")
    run_cli(*args, cwd=tmp_path)
    dirs = sorted(p.parent for p in (tmp_path / "results").rglob("metrics.json"))
    assert len(dirs) == 2
    rerun = run_cli(*args, cwd=tmp_path)
    assert rerun.stdout.count("cached") == 2, rerun.stdout


def test_editing_an_input_file_invalidates_the_cache_and_restoring_it_does_not(tmp_path: Path) -> None:
    root = tmp_path / "kitti"
    shutil.copytree(DATA, root)
    args = (SCENES, f"dataset.root={root}", f"results_dir={tmp_path / 'results'}")
    first = run_cli(*args, cwd=tmp_path)
    original = (root / "detections" / "pointrcnn" / "0003.txt").read_bytes()
    edit_first_score(root / "detections" / "pointrcnn" / "0003.txt")
    edited = run_cli(*args, cwd=tmp_path)
    assert "cached" not in edited.stdout
    (root / "detections" / "pointrcnn" / "0003.txt").write_bytes(original)
    (root / "training" / "label_02" / "0003.txt").write_text(
        (root / "training" / "label_02" / "0003.txt").read_text() + "\n")  # labels are inputs too
    relabelled = run_cli(*args, cwd=tmp_path)
    assert "cached" not in relabelled.stdout and mota_of(relabelled) == mota_of(first)
    assert "cached" in run_cli(*args, cwd=tmp_path).stdout


def _settings(output_dir: Path):
    from framework.evaluation.prepare import EvalParams
    from framework.runner import RunSettings

    return RunSettings(detector={"name": "pointrcnn", "path": str(DATA / "detections" / "pointrcnn")},
                       tracker={"name": "none"}, dataset_root=DATA, scenes=["3:0-10"], eval=EvalParams(),
                       output_dir=output_dir, progress=False, config_hash="test")


def test_a_code_change_invalidates_the_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import framework.identity as identity
    from framework.runner import cached_result, execute, plan_run

    execute(plan_run(_settings(tmp_path / "run")))
    cached, why = cached_result(plan_run(_settings(tmp_path / "run")))
    assert cached is not None, why
    monkeypatch.setattr(identity, "source_digest", lambda: "0" * 64)
    cached, why = cached_result(plan_run(_settings(tmp_path / "run")))
    assert cached is None and "code" in why


def test_a_third_party_plugin_module_is_part_of_the_code_identity(tmp_path: Path) -> None:
    import types

    from framework.identity import code_identity

    module_file = tmp_path / "my_plugin.py"
    module_file.write_text("X = 1\n")
    module = types.ModuleType("my_plugin")
    module.__file__ = str(module_file)
    before = code_identity([module])["plugins"]["my_plugin"]["sha256"]
    module_file.write_text("X = 2\n")
    assert code_identity([module])["plugins"]["my_plugin"]["sha256"] != before


def test_metrics_record_the_cache_key_inputs_and_compile_time(tmp_path: Path) -> None:
    from framework.runner import execute, plan_run

    metrics = execute(plan_run(_settings(tmp_path / "run")))
    files = metrics["inputs"]["files"]
    assert str((DATA / "training" / "label_02" / "0003.txt").resolve()) in files
    assert str((DATA / "detections" / "pointrcnn" / "0003.txt").resolve()) in files
    assert set(metrics["identity"]) == {"config_hash", "code", "lidar_per_scene"}
    assert metrics["compile_seconds"] >= 0 and metrics["data"]["embedded"] is True


def test_a_run_that_fails_half_way_leaves_the_previous_result_and_evaluation_agrees(tmp_path: Path) -> None:
    root = tmp_path / "kitti"
    shutil.copytree(DATA, root)
    args = ('dataset.scenes=["3:0-40","1:0-20"]', f"dataset.root={root}", f"results_dir={tmp_path / 'results'}")
    first = run_cli(*args, cwd=tmp_path)
    run_dir = run_dir_of(first)
    before = {p.relative_to(run_dir): p.read_bytes() for p in run_dir.rglob("*") if p.is_file()
              and ".hydra" not in p.parts and p.name != "run.log"}
    edit_first_score(root / "detections" / "pointrcnn" / "0003.txt")  # changes the numbers of scene 0 ...
    detections = root / "detections" / "pointrcnn" / "0001.txt"
    detections.write_text(detections.read_text() + "1,2,not-a-number\n")  # ... and scene 1 fails to parse
    failed = run_cli(*args, cwd=tmp_path, check=False)
    assert failed.returncode == 2 and "0001.txt" in failed.stderr and len(failed.stderr.strip().splitlines()) == 1
    after = {p.relative_to(run_dir): p.read_bytes() for p in run_dir.rglob("*") if p.is_file()
             and ".hydra" not in p.parts and p.name != "run.log"}
    assert after == before  # the previous complete result, untouched
    assert not list(run_dir.glob(".staging-*"))
    check = subprocess.run([sys.executable, "-m", "framework.evaluation", str(run_dir), "--check"], cwd=REPO,
                           capture_output=True, text=True, timeout=300, env={**os.environ, "MPLBACKEND": "Agg"})
    assert check.returncode == 0, check.stderr


def test_staged_commit_removes_metrics_before_moving_results(tmp_path: Path) -> None:
    """A crash between the two steps of the swap leaves no metrics.json (nothing taken for a result)."""
    from framework.run_dir import StagedRun

    out = tmp_path / "run"
    (out / "estimates").mkdir(parents=True)
    (out / "estimates" / "0000.txt").write_text("old")
    (out / "metrics.json").write_text('{"mota": 1}')
    staged = StagedRun(out)
    stage = staged.open()
    (stage / "estimates").mkdir()
    (stage / "estimates" / "0000.txt").write_text("new")
    (stage / "metrics.json").write_text('{"mota": 2}')
    real_replace = os.replace
    calls = []

    def crash_on_second(src, dst):
        calls.append(dst)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        return real_replace(src, dst)

    os.replace = crash_on_second
    try:
        with pytest.raises(OSError):
            staged.commit()
    finally:
        os.replace = real_replace
    assert not (out / "metrics.json").exists()
    staged.discard()
    assert not stage.exists()


def test_junk_metrics_json_is_rerun_in_a_run_and_skipped_by_reports(tmp_path: Path) -> None:
    results = tmp_path / "results"
    first = run_cli(SCENES, "tracker=none", f"results_dir={results}", cwd=tmp_path)
    metrics = run_dir_of(first) / "metrics.json"
    for junk in ("not json at all", "[1, 2, 3]", '{"mota": 1.0}'):
        metrics.write_text(junk)
        rerun = run_cli(SCENES, "tracker=none", f"results_dir={results}", cwd=tmp_path)
        assert "cached" not in rerun.stdout and json.loads(metrics.read_text())["tracker"] == "none"
    (results / "runs" / "junk").mkdir(parents=True)
    for i, junk in enumerate(("not json", "[]", '{"a": 1}')):
        (results / "runs" / "junk" / str(i)).mkdir()
        (results / "runs" / "junk" / str(i) / "metrics.json").write_text(junk)
    for mode in ("report", "paper_table"):
        result = run_cli(f"mode={mode}", f"results_dir={results}", cwd=tmp_path)
        assert "Traceback" not in result.stderr and "skipping" in result.stderr + result.stdout


def test_a_stale_failed_json_of_an_earlier_grid_does_not_fail_a_new_one(tmp_path: Path) -> None:
    results = tmp_path / "results"
    stale = results / "runs" / "pointrcnn" / "none"
    stale.mkdir(parents=True)
    (stale / "failed.json").write_text(json.dumps({"error": "an old failure", "traceback": None}))
    grid = run_cli("-m", SCENES, "tracker=none", "seed=0,1", f"results_dir={results}", cwd=tmp_path, check=False)
    assert grid.returncode == 0, grid.stdout + grid.stderr
    assert "0 failed run(s)" in grid.stdout


def test_the_embedded_data_manifest_lists_every_embedded_file_with_its_digest() -> None:
    """``data/SHA256SUMS`` decides which runs stand beside the paper: it must describe ``data/`` exactly
    (after changing embedded data: ``python -m framework.identity --write-manifest``)."""
    from framework.identity import EMBEDDED_DATA, EMBEDDED_MANIFEST, embedded_digests
    from framework.inputs import file_digest

    files = {str(p.resolve()): file_digest(p) for p in EMBEDDED_DATA.rglob("*") if p.is_file()
             and p != EMBEDDED_MANIFEST}
    assert embedded_digests() == files
