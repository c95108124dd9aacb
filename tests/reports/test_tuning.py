"""Held-out tuning (framework/heldout.py): thresholds and cutoffs chosen on scenes 10–20 only, applied to 0–9."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from evaluation_cases import CALIB, car, ground_truth, table

from framework import heldout, tune
from framework import rows as row_files
from framework.config import REPO_ROOT
from framework.estimates import EstimateTable
from framework.evaluation.evaluate import SceneData, evaluate_scenes
from framework.evaluation.prepare import EvalParams
from framework.evaluation.units import recombine
from framework.ground_truth import CAR
from framework.io import atomic_write_json
from framework.kitti.calib import read_calibration
from framework.kitti.labels import read_tracking_labels
from framework.reports import paper_table
from framework.reports.tables import PAPER_SCENES
from framework.rows import CONF_ROW

TRAIN_SCENES = [[s, 0, 100] for s in range(10, 21)]
EMBEDDED = REPO_ROOT / "data" / "kitti"


# Two cars for three frames, a switch, a miss and false positives at several scores (test_units.py's golden case
# plus two false positives), so MOTA rises, peaks and falls again along the threshold sweep.
LABELS = {f: ground_truth(f, [10, 11], [car(15, 2), car(20, -3)]) for f in range(3)}
ESTIMATES = table([
    (0, 1, car(15.1, 2.0), 0.9), (0, 2, car(20.0, -3.1), 0.8), (0, 5, car(40.0, 8.0), 0.3),
    (1, 1, car(15.0, 2.1), 0.9), (1, 3, car(20.2, -3.0), 0.4), (1, 4, car(30.0, 0.0), 0.5),
    (2, 1, car(15.0, 2.0), 0.9), (2, 6, car(45.0, -8.0), 0.2),
])


@pytest.mark.parametrize("threshold", [1.0, 0.95, 0.9, 0.85, 0.8, 0.6, 0.5, 0.45, 0.4, 0.3, 0.25, 0.2, 0.1, 0.0])
def test_a_fixed_threshold_scores_what_the_curves_say(threshold: float) -> None:
    """evaluate_scenes(threshold=τ): MOTA = the curves at τ = the per-scene counts recombined, at any τ."""
    scenes = [SceneData(0, 0, 3, LABELS, CALIB, ESTIMATES), SceneData(1, 0, 3, LABELS, CALIB, ESTIMATES)]
    fixed, curves, _ = evaluate_scenes(scenes, EvalParams(), threshold=threshold)
    assert fixed["threshold"] == threshold and fixed["threshold_policy"] == "fixed"
    assert fixed["mota"] == pytest.approx(heldout.mota_at_threshold(curves, threshold), abs=1e-12)
    assert recombine(fixed["per_scene_sums"], "mota") == pytest.approx(fixed["mota"], abs=1e-12)
    assert recombine(fixed["per_scene_sums"], "hota") == pytest.approx(fixed["hota"], abs=1e-9)
    assert sum(fixed["per_scene_sums"]["tp"]) == fixed["tp"] and sum(fixed["per_scene_sums"]["fp"]) == fixed["fp"]


def test_the_default_is_unchanged_and_the_best_threshold_reproduces_it() -> None:
    scenes = [SceneData(0, 0, 3, LABELS, CALIB, ESTIMATES)]
    best, _, _ = evaluate_scenes(scenes, EvalParams())
    assert "threshold_policy" not in best and best["mota"] == pytest.approx(100 * 4 / 6)  # 4 TP, 0 FP at τ = 0.8
    fixed, _, _ = evaluate_scenes(scenes, EvalParams(), threshold=best["threshold"])
    for key in ("mota", "motp", "hota", "idf1", "clear_mota", "tp", "fp", "fn", "id_switches", "per_scene",
                "per_scene_sums"):
        assert fixed[key] == best[key], key
    low, _, _ = evaluate_scenes(scenes, EvalParams(), threshold=0.0)  # everything kept: below the best
    assert low["mota"] == pytest.approx(100 * (2 * 5 - 8 - 1) / 6)  # 5 TP of 8 kept, 1 switch
    assert low["mota"] < best["mota"]
    nothing, _, _ = evaluate_scenes(scenes, EvalParams(), threshold=math.inf)
    assert nothing["mota"] == 0.0 and nothing["tp"] == nothing["fp"] == 0


# --------------------------------------------------------------------------------------------------
# A constructed results folder: PointRCNN / PDFMHT on the paper's scenes and on scenes 10-20

CONFIG = {"detector": {"name": "pointrcnn", "min_probability": 0.03}, "tracker": {"name": "pdfmht"},
          "eval": {**EvalParams().__dict__, "scored_classes": ["Car"]}, "seed": 0, "lidar": "auto"}


def _run_metrics(scenes: list, threshold: float, mota: float, dataset_root: Path, variant: str) -> dict:
    return {"detector": "pointrcnn", "tracker": "pdfmht", "variant": variant, "scenes": scenes, "mota": mota,
            "threshold": threshold, "tp": 100, "fp": 10, "n_gt": 8307, "hota": 70.0, "motp": 80.0, "id_switches": 0,
            "clear_id_switches": 0, "data": {"embedded": True},
            "config": {**CONFIG, "dataset_root": str(dataset_root)}}


def _curves(best_at: float) -> pd.DataFrame:
    """A sweep whose MOTA peaks at ``best_at``."""
    thresholds = np.round(np.arange(0.95, 0.0, -0.05), 2)
    mota = 0.8 - 2.0 * (thresholds - best_at) ** 2
    return pd.DataFrame({"threshold": thresholds, "recall": 0.9, "precision": 0.9, "close_fit_recall": 0.5,
                         "id_switches": 0, "mota": mota, "tp": 100, "fp": 10, "motp": 0.8})


def _write_run(path: Path, metrics: dict, curves: pd.DataFrame | None = None) -> None:
    path.mkdir(parents=True, exist_ok=True)
    (path / "metrics.json").write_text(json.dumps(metrics))
    if curves is not None:
        curves.to_csv(path / "curves.csv", index=False)


def _heldout_row(results: Path, rescore: bool = False) -> pd.Series:
    table = paper_table.build_paper_table(results, rescore=rescore)
    return table.set_index("paper_key").loc["PointRCNN / PDFMHT"]


def test_the_threshold_comes_from_the_train_run_only(tmp_path: Path) -> None:
    """Changing the test run's curves (or its own best threshold) changes its held-out MOTA, never the threshold."""
    test_dir, train_dir = tmp_path / "runs/pointrcnn/pdfmht-dataset.scenes=paper", tmp_path / "runs/pointrcnn/t"
    _write_run(test_dir, _run_metrics(PAPER_SCENES, 0.3, 80.0, EMBEDDED, "dataset.scenes=paper"), _curves(0.3))
    _write_run(train_dir, _run_metrics(TRAIN_SCENES, 0.6, 85.0, EMBEDDED, "dataset.scenes=train"), _curves(0.6))
    row = _heldout_row(tmp_path)
    assert row["heldout_threshold"] == 0.6 and row["threshold"] == 0.3 and row["train_mota"] == 85.0
    assert row["heldout_mota"] == pytest.approx(100 * (0.8 - 2.0 * 0.3**2))  # the test curves at 0.6

    _write_run(test_dir, _run_metrics(PAPER_SCENES, 0.15, 80.0, EMBEDDED, "dataset.scenes=paper"), _curves(0.15))
    moved = _heldout_row(tmp_path)
    assert moved["heldout_threshold"] == 0.6  # the test scenes do not choose it
    assert moved["heldout_mota"] == pytest.approx(100 * (0.8 - 2.0 * 0.45**2))

    _write_run(train_dir, _run_metrics(TRAIN_SCENES, 0.5, 85.0, EMBEDDED, "dataset.scenes=train"), _curves(0.5))
    assert _heldout_row(tmp_path)["heldout_threshold"] == 0.5  # the train run does

    other = _run_metrics(TRAIN_SCENES, 0.9, 85.0, EMBEDDED, "dataset.scenes=train")
    other["config"] = {**other["config"], "tracker": {"name": "pdfmht", "genuity": False}}
    _write_run(tmp_path / "runs/pointrcnn/u", other)  # another setting's train run is never taken
    assert _heldout_row(tmp_path)["heldout_threshold"] == 0.5


def test_no_train_run_no_heldout_number_and_a_partial_grid_fails_the_check(tmp_path: Path) -> None:
    test_dir = tmp_path / "runs/pointrcnn/pdfmht"
    _write_run(test_dir, _run_metrics(PAPER_SCENES, 0.3, 80.0, EMBEDDED, ""), _curves(0.3))
    table = paper_table.build_paper_table(tmp_path, rescore=False)
    assert table["heldout_mota"].isna().all()
    assert not any("scenes 10-20" in f for f in paper_table.check_gaps(table, "pointrcnn"))  # no train run at all
    wo = _run_metrics(PAPER_SCENES, 0.3, 80.0, EMBEDDED, "genuity=false")
    wo["config"] = {**wo["config"], "tracker": {"name": "pdfmht", "genuity": False}}
    _write_run(tmp_path / "runs/pointrcnn/pdfmht-genuity=false", wo, _curves(0.3))
    _write_run(tmp_path / "runs/pointrcnn/t", _run_metrics(TRAIN_SCENES, 0.6, 85.0, EMBEDDED, "dataset.scenes=train"))
    table = paper_table.build_paper_table(tmp_path, rescore=False)
    failures = paper_table.check_gaps(table, "pointrcnn")
    assert any(f.startswith("PointRCNN / w/o Genuity, cutoff 0.15 (authors' note): no run on scenes 10-20")
               for f in failures)
    assert not any(f.startswith("PointRCNN / PDFMHT:") and "10-20" in f for f in failures)
    cutoff_rows = [r for r in row_files.row_configs() if r.base and r.block == "pointrcnn"]
    assert not any("tuned on" in f for f in failures)  # no tuned-cutoff row has run: none is required
    if cutoff_rows:  # once one has run, every one must
        one = cutoff_rows[0]
        cut = _run_metrics(PAPER_SCENES, 0.3, 80.0, EMBEDDED, row_files.row_variant(one))
        _write_run(tmp_path / "runs/pointrcnn/cut", {**cut, "tracker": one.tracker}, _curves(0.3))
        failures = paper_table.check_gaps(paper_table.build_paper_table(tmp_path, rescore=False), "pointrcnn")
        assert sum("tuned on 10–20): n_gt nan" in f for f in failures) == len(cutoff_rows) - 1


def _tiny_tree(root: Path, frames: int = 25) -> None:
    """The paper's ten sequences with real labels and calibration, labels kept for ``frames`` frames of each scene."""
    for sub in ("label_02", "calib"):
        (root / "training" / sub).mkdir(parents=True)
    for sequence, first, _ in PAPER_SCENES:
        shutil.copy(EMBEDDED / "training" / "calib" / f"{sequence:04d}.txt", root / "training" / "calib")
        lines = (EMBEDDED / "training" / "label_02" / f"{sequence:04d}.txt").read_text().splitlines()
        keep = [line for line in lines if first + 100 <= int(line.split()[0]) < first + 100 + frames]
        (root / "training" / "label_02" / f"{sequence:04d}.txt").write_text("\n".join(keep) + "\n")


def _estimates(labels: dict, rng: np.random.Generator) -> EstimateTable:
    """Cars of the labels, most found (true scores high), some missed, plus false positives (scores lower)."""
    rows = []
    for frame, gt in sorted(labels.items()):
        for track, category, box in zip(gt.track_id, gt.category, gt.boxes.bev, strict=True):
            if category == CAR and track >= 0 and rng.random() < 0.85:
                rows.append((frame, int(track) + 1, [*box[:2] + rng.normal(0, 0.1, 2), *box[2:]],
                             float(rng.uniform(0.3, 1.0))))
        if rng.random() < 0.5:
            rows.append((frame, 900 + frame, [30.0, rng.uniform(-10, 10), 0.0, 2.0, 0.9], float(rng.uniform(0.1, 0.8))))
    return table(rows)


def test_the_heldout_mota_is_the_test_run_rescored_at_the_train_threshold(tmp_path: Path) -> None:
    """Through the table builder: the held-out MOTA is the test run's written estimates re-scored at τ(10–20) —
    equal to scoring them at τ directly and to the test curves at τ — with an interval from the per-scene
    counts at τ; a second build reads the cache and gives the same numbers."""
    root = tmp_path / "kitti"
    _tiny_tree(root)
    rng = np.random.default_rng(0)
    test_dir = tmp_path / "results" / "runs" / "pointrcnn" / "pdfmht"
    (test_dir / "estimates").mkdir(parents=True)
    scenes = []
    for sequence, first, end in PAPER_SCENES:
        calibration = read_calibration(root / "training" / "calib" / f"{sequence:04d}.txt")
        labels = read_tracking_labels(root / "training" / "label_02" / f"{sequence:04d}.txt")
        path = test_dir / "estimates" / f"{sequence:04d}.txt"
        _estimates(labels, rng).to_kitti_text(path, calibration)
        scenes.append(SceneData(sequence, first, end, labels, calibration, EstimateTable.read_kitti_text(path)))
    train_threshold = 0.7  # the train run's best: above the test run's own best, so it loses true cars
    direct, curves, _ = evaluate_scenes(scenes, EvalParams(), threshold=train_threshold)
    curves.to_csv(test_dir / "curves.csv", index=False)
    best = int(np.argmax(curves["mota"]))
    stored = {"detector": "pointrcnn", "tracker": "pdfmht", "variant": "", "scenes": PAPER_SCENES,
              "mota": 100 * float(curves["mota"][best]), "threshold": float(curves["threshold"][best]),
              "n_gt": direct["n_gt"], "data": {"embedded": True}, "config": {**CONFIG, "dataset_root": str(root)}}
    atomic_write_json(test_dir / "metrics.json", stored)
    _write_run(tmp_path / "results" / "runs" / "pointrcnn" / "pdfmht-dataset.scenes=train",
               _run_metrics(TRAIN_SCENES, train_threshold, 85.0, root, "dataset.scenes=train"))

    row = _heldout_row(tmp_path / "results", rescore=True)
    assert row["heldout_threshold"] == train_threshold and stored["threshold"] < train_threshold
    assert row["heldout_mota"] == direct["mota"] == pytest.approx(heldout.mota_at_threshold(curves, train_threshold),
                                                                  abs=1e-12)
    assert 0 < row["heldout_mota"] < row["mota"]  # the paper protocol maximises over τ on these very scenes
    assert row["heldout_mota_low"] < row["heldout_mota"] < row["heldout_mota_high"]
    assert row["heldout_hota"] == pytest.approx(direct["hota"], abs=1e-12)
    (cache,) = (tmp_path / "results" / "heldout").glob("*.json")
    assert json.loads(cache.read_text())["metrics"]["per_scene_sums"] == direct["per_scene_sums"]
    again = _heldout_row(tmp_path / "results", rescore=True)
    assert again["heldout_mota"] == row["heldout_mota"] and again["heldout_mota_low"] == row["heldout_mota_low"]


# --------------------------------------------------------------------------------------------------
# mode=tune

#: MOTA on scenes 10-20 of each row at each cutoff (tune.DEFAULT_VALUES): w/o genuity peaks at 0.25 (tied with
#: 0.35), PDFMHT at 0.5, AB3DMOT at the edge (0.8); the mean of the rows peaks at 0.5.
GRID = {"pointrcnn-pdfmht": [85.6, 85.7, 85.9, 86.0, 86.1, 86.3, 86.2, 86.0],
        "pointrcnn-wo_detectability": [85.5, 85.6, 85.8, 85.9, 86.0, 86.2, 86.1, 85.9],
        "pointrcnn-wo_genuity": [68.0, 77.0, 81.0, 84.5, 84.5, 84.0, 83.0, 82.0],
        "pointrcnn-ab3dmot": [83.7, 83.8, 83.9, 84.5, 84.6, 84.8, 84.9, 85.0]}


@pytest.fixture()
def rows_dir(tmp_path: Path) -> Path:
    out = tmp_path / "row"
    out.mkdir()
    for path in CONF_ROW.glob("pointrcnn-*.yaml"):
        if "cutoff" not in path.name:
            shutil.copy(path, out)
    return out


def _fake_runner(calls: list):
    def run(job: tune.TuneJob) -> tuple[Path, dict]:
        calls.append(job)
        mota = GRID[job.row.name][list(tune.DEFAULT_VALUES).index(job.value)]
        return Path(f"/runs/{job.row.name}/{job.value}"), {"mota": mota, "threshold": 0.5, "hota": 70.0,
                                                            "n_gt": 10183, "scenes": TRAIN_SCENES}
    return run


def test_tune_picks_the_argmax_of_the_objective_on_the_train_runs(tmp_path: Path, rows_dir: Path) -> None:
    calls: list[tune.TuneJob] = []
    summary = tune.tune_block("pointrcnn", tmp_path / "results", runner=_fake_runner(calls), row_dir=rows_dir)
    assert summary["objective"] == "pointrcnn-wo_genuity"
    assert summary["chosen"] == 0.25  # w/o genuity's best; the tie with 0.35 goes to the smaller cutoff
    assert summary["per_row"]["pointrcnn-pdfmht"]["best"] == 0.5 and not summary["at_edge_of_grid"]
    assert len(calls) == 4 * len(tune.DEFAULT_VALUES)
    by = {(j.row.name, j.value): j.overrides for j in calls}
    assert by[("pointrcnn-pdfmht", 0.0)] == ()  # below the detector's own 0.03: nothing changes
    assert by[("pointrcnn-pdfmht", 0.25)] == ("detector.min_probability=0.25",)
    assert by[("pointrcnn-wo_genuity", 0.0)] == ("tracker.genuity=false", "tracker.no_genuity_min_probability=0")
    assert by[("pointrcnn-wo_genuity", 0.5)] == ("tracker.genuity=false", "detector.min_probability=0.5",
                                                 "tracker.no_genuity_min_probability=0")
    assert by[("pointrcnn-ab3dmot", 0.15)] == ("detector.min_probability=0.15",)

    out = tmp_path / "results" / "tune"
    assert "**Chosen cutoff: 0.25**" in (out / "pointrcnn.md").read_text()
    grid = pd.read_csv(out / "pointrcnn.csv")
    assert len(grid) == 4 * len(tune.DEFAULT_VALUES)
    assert grid.loc[grid["row"] == "pointrcnn-wo_genuity", "mota"].max() == 84.5
    assert yaml.safe_load((out / "pointrcnn.yaml").read_text())["chosen"] == 0.25
    written = sorted(p.name for p in rows_dir.glob("*cutoff*.yaml"))
    assert written == ["pointrcnn-cutoff_ab3dmot.yaml", "pointrcnn-cutoff_pdfmht.yaml",
                       "pointrcnn-cutoff_wo_detectability.yaml", "pointrcnn-cutoff_wo_genuity.yaml"]
    for path in rows_dir.glob("*cutoff*.yaml"):
        row = row_files.read_row(path)
        assert row.cutoff == 0.25 and "cutoff 0.25 (tuned on 10–20)" in row.paper_row
        assert "detector.min_probability=0.25" in row.overrides  # the same cut on every row of the block
        assert yaml.safe_load(path.read_text())["detector"]["min_probability"] == 0.25
    assert row_files.read_row(rows_dir / "pointrcnn-cutoff_wo_genuity.yaml").settings == {
        "tracker": {"genuity": False, "no_genuity_min_probability": 0}, "detector": {"min_probability": 0.25}}


def test_tune_objective_mean_and_a_named_row(tmp_path: Path, rows_dir: Path) -> None:
    kwargs = {"runner": _fake_runner([]), "row_dir": rows_dir, "write_rows": False}
    mean = tune.tune_block("pointrcnn", tmp_path / "a", objective="mean", **kwargs)
    assert mean["chosen"] == 0.5 and not mean["at_edge_of_grid"] and not list(rows_dir.glob("*cutoff*"))
    assert "| mean of the rows |" in (tmp_path / "a" / "tune" / "pointrcnn.md").read_text()
    edge = tune.tune_block("pointrcnn", tmp_path / "b", objective="pointrcnn-ab3dmot", **kwargs)
    assert edge["chosen"] == 0.8 and edge["at_edge_of_grid"]
    assert "the largest value tried" in (tmp_path / "b" / "tune" / "pointrcnn.md").read_text()
    with pytest.raises(tune.ConfigError, match=r"tune\.objective"):
        tune.tune_block("pointrcnn", tmp_path / "c", objective="nope", **kwargs)
    with pytest.raises(tune.ConfigError, match="no rows"):
        tune.tune_block("nope", tmp_path / "d", **kwargs)


def test_tune_grid_objective_sweeps_the_objective_alone_and_chooses_the_same(tmp_path: Path, rows_dir: Path) -> None:
    full = tune.tune_block("pointrcnn", tmp_path / "a", runner=_fake_runner([]), row_dir=rows_dir, write_rows=False)
    calls: list[tune.TuneJob] = []
    short = tune.tune_block("pointrcnn", tmp_path / "b", runner=_fake_runner(calls), row_dir=rows_dir,
                              write_rows=False, grid_kind="objective")
    assert short["chosen"] == full["chosen"] == 0.25 and short["grid"] == "objective"
    # 8 cutoffs of w/o genuity, then the three other rows once each, at the choice
    assert len(calls) == len(tune.DEFAULT_VALUES) + 3
    assert {j.value for j in calls if j.row.name != "pointrcnn-wo_genuity"} == {0.25}
    text = (tmp_path / "b" / "tune" / "pointrcnn.md").read_text()
    assert "**Chosen cutoff: 0.25**" in text and "(run at the choice only)" in text
    with pytest.raises(tune.ConfigError, match=r"tune\.grid"):
        tune.tune_block("pointrcnn", tmp_path / "c", runner=_fake_runner([]), row_dir=rows_dir, grid_kind="half")


def test_choose_cutoff_reads_only_the_objective_and_breaks_ties_low() -> None:
    grid = pd.DataFrame({"row": ["a"] * 3 + ["b"] * 3, "value": [0.0, 0.1, 0.2] * 2,
                         "mota": [70.0, 72.0, 72.0, 90.0, 80.0, 70.0]})
    assert tune.choose_cutoff(grid, "a")[0] == 0.1
    assert tune.choose_cutoff(grid, "b")[0] == 0.0
    assert tune.choose_cutoff(grid, "mean")[0] == 0.0  # means 80, 76, 71


def test_every_cut_key_removes_what_the_no_genuity_cut_removes() -> None:
    """The detectors' own cut keeps p > min_probability, as PDFMHT's no-genuity cut keeps p > its value."""
    import inspect

    from plugins.detectors import pointrcnn
    from plugins.trackers.pdfmht import tracker

    assert "(prob > p.min_probability)" in inspect.getsource(pointrcnn.PointRCNN.detect)
    assert "probability > p.no_genuity_min_probability" in inspect.getsource(tracker.PDFMHT.step)
    for block in ("pointrcnn", "voxeljones", "monogrnet"):
        for row in row_files.block_rows(block):
            key, default = tune.cut_key(row)
            assert key.lstrip("+").endswith("min_probability") and 0 <= default <= 0.03


@pytest.fixture(scope="module")
def run_scene3(tmp_path_factory: pytest.TempPathFactory):
    """Run PointRCNN on 80 frames of scene 3 in-process (about a second a run) with extra overrides: estimates text."""
    from hydra import compose, initialize_config_dir

    from framework.config import CONF_DIR, register_configs, settings_from_config
    from framework.plugins import build_registry
    from framework.runner import run

    registry = build_registry()
    register_configs(registry)
    out = tmp_path_factory.mktemp("scene3")
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        def go(*overrides: str) -> str:
            cfg = compose("config", overrides=[*overrides, 'dataset.scenes=["3:0-80"]', "progress=false"])
            run_dir = out / str(abs(hash(overrides)))
            run(settings_from_config(cfg, run_dir, ""), registry)
            return (run_dir / "estimates" / "0003.txt").read_text()
        yield go


def test_the_detector_cut_drops_exactly_what_the_no_genuity_cut_drops(run_scene3) -> None:
    """w/o genuity with the tracker's 0.15 cut and with the detector's 0.15 cut: byte-identical estimates."""
    tracker_cut = run_scene3("tracker.genuity=false")  # no_genuity_min_probability = 0.15, the authors' note
    row = next(r for r in row_files.block_rows("pointrcnn") if r.name == "pointrcnn-wo_genuity")
    detector_cut = run_scene3(*row.overrides, *tune.cutoff_overrides(row, tune.AUTHORS_CUTOFF))
    assert detector_cut == tracker_cut
    assert run_scene3("tracker.genuity=false", "tracker.no_genuity_min_probability=0") != tracker_cut  # it matters
