"""Per-unit counts (metrics["per_scene_sums"], ["per_block"]): they recombine to the run's own MOTA and HOTA exactly."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from evaluation_cases import CALIB, car, ground_truth, table

from framework.config import REPO_ROOT
from framework.evaluation.evaluate import SceneData, evaluate_scenes
from framework.evaluation.metrics import SequenceMatches, hota_metrics
from framework.evaluation.prepare import EvalParams
from framework.evaluation.units import BLOCK_FRAMES, HOTA_FIELDS, MIN_SCENES, MOTA_FIELDS, frame_hota_sums, recombine

# The golden sequence of test_paper_metrics.py: two scored cars for three frames; track 1 follows car 10, car 11
# is followed by track 2, then track 3 (a switch), then missed; frame 1 has a false positive (track 4).
PARAMS = EvalParams()


LABELS = {f: ground_truth(f, [10, 11], [car(15, 2), car(20, -3)]) for f in range(3)}
ESTIMATES = table([
    (0, 1, car(15.1, 2.0), 0.9), (0, 2, car(20.0, -3.1), 0.8),
    (1, 1, car(15.0, 2.1), 0.9), (1, 3, car(20.2, -3.0), 0.4), (1, 4, car(30.0, 0.0), 0.5),
    (2, 1, car(15.0, 2.0), 0.9),
])


@pytest.fixture(scope="module")
def real_run(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """``python run.py tracker=none dataset.scenes=[0,3]``: real PointRCNN detections on two scenes (~3 s)."""
    results = tmp_path_factory.mktemp("units")
    cmd = [sys.executable, "run.py", "tracker=none", "dataset.scenes=[0,3]", f"results_dir={results}",
           "progress=false"]
    done = subprocess.run(cmd, cwd=REPO_ROOT, capture_output=True, text=True, env={**os.environ, "MPLBACKEND": "Agg"},
                          timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    (path,) = results.glob("runs/*/*/metrics.json")
    return json.loads(path.read_text())


def test_per_scene_and_per_block_recombine_to_the_headline_numbers(real_run: dict) -> None:
    m = real_run
    scenes, blocks = m["per_scene_sums"], m["per_block"]
    assert recombine(scenes, "mota") == m["mota"]  # bit-identical: the same integer expression as the sweep
    assert recombine(blocks, "mota") == m["mota"]
    for key in ("hota", "deta", "assa"):
        assert recombine(scenes, key) == pytest.approx(m[key], abs=1e-9)
        assert recombine(blocks, key) == pytest.approx(m[key], abs=1e-9)  # two scenes < MIN_SCENES: block HOTA too
    assert recombine(scenes, "hota") == m["hota"]
    for units in (scenes, blocks):
        assert sum(units["n_gt"]) == m["n_gt"]
        assert sum(units["tp"]) == m["tp"] and sum(units["fp"]) == m["fp"] and sum(units["fn"]) == m["fn"]
        assert sum(units["ids"]) == m["id_switches"]
        assert np.all(np.asarray(units["fn"]) == np.asarray(units["n_gt"]) - np.asarray(units["tp"]))


def test_blocks_tile_each_scene_and_add_up_to_it(real_run: dict) -> None:
    scenes, blocks = real_run["per_scene_sums"], real_run["per_block"]
    assert blocks["block_frames"] == BLOCK_FRAMES
    for i, sequence in enumerate(scenes["sequence"]):
        mine = [j for j, s in enumerate(blocks["sequence"]) if s == sequence]
        starts, ends = np.asarray(blocks["first_frame"])[mine], np.asarray(blocks["end_frame"])[mine]
        assert starts[0] == scenes["first_frame"][i] and ends[-1] == scenes["end_frame"][i]
        assert np.all(starts[1:] == ends[:-1]) and np.all(ends - starts <= BLOCK_FRAMES)
        for key in MOTA_FIELDS:
            assert sum(np.asarray(blocks[key])[mine]) == scenes[key][i]
        for key in HOTA_FIELDS:
            total = np.asarray(blocks[key])[mine].sum(0)
            if key == "hota_assa_sum":
                np.testing.assert_allclose(total, scenes[key][i], rtol=1e-12, atol=1e-9)
            else:
                assert total.tolist() == scenes[key][i]  # the same matching: TP, FN, FP split by frame exactly


def test_golden_sequence_counts_at_the_best_threshold() -> None:
    """The three-frame golden sequence: best MOTA 4/6 at τ = 0.8 (TP 4, FP 0, FN 2, no switch)."""
    metrics, _, _ = evaluate_scenes([SceneData(0, 0, 3, LABELS, CALIB, ESTIMATES)], PARAMS)
    scenes = metrics["per_scene_sums"]
    assert {k: scenes[k] for k in MOTA_FIELDS} == {"n_gt": [6], "tp": [4], "fp": [0], "fn": [2], "ids": [0]}
    assert recombine(scenes, "mota") == metrics["mota"] == pytest.approx(100 * 4 / 6)


def test_a_run_reporting_nothing_has_zero_counts() -> None:
    """Only false positives: the best MOTA is reporting nothing (0), and so are the units."""
    false_only = table([(f, 7, car(40.0, 8.0), 0.9) for f in range(3)])
    metrics, _, _ = evaluate_scenes([SceneData(0, 0, 3, LABELS, CALIB, false_only)], PARAMS)
    assert metrics["mota"] == 0.0
    assert {k: metrics["per_scene_sums"][k] for k in ("tp", "fp", "ids")} == {"tp": [0], "fp": [0], "ids": [0]}
    assert recombine(metrics["per_scene_sums"], "mota") == 0.0


def test_many_scenes_store_block_mota_counts_only() -> None:
    scenes = [SceneData(s, 0, 3, LABELS, CALIB, ESTIMATES) for s in range(MIN_SCENES)]
    metrics, _, _ = evaluate_scenes(scenes, PARAMS)
    assert not any(k in metrics["per_block"] for k in HOTA_FIELDS)
    assert all(k in metrics["per_scene_sums"] for k in HOTA_FIELDS)
    assert recombine(metrics["per_scene_sums"], "hota") == metrics["hota"]
    assert recombine(metrics["per_block"], "mota") == metrics["mota"]


@pytest.mark.parametrize("seed", range(6))
def test_frame_hota_sums_add_up_to_hota_metrics(seed: int) -> None:
    """Random sequences with id churn: the per-frame split of HOTA's sums equals hota_metrics' totals."""
    rng = np.random.default_rng(seed)
    gts, trks, sims = [], [], []
    for _ in range(int(rng.integers(1, 25))):
        gt = rng.choice(8, size=int(rng.integers(0, 5)), replace=False)
        trk = rng.choice(12, size=int(rng.integers(0, 6)), replace=False)
        sim = rng.random((len(gt), len(trk))) * (rng.random((len(gt), len(trk))) < 0.6)
        gts.append(gt)
        trks.append(trk)
        sims.append(sim)
    seq = SequenceMatches(gts, trks, sims)
    parts, whole = frame_hota_sums(seq), hota_metrics(seq)
    for key, source in zip(HOTA_FIELDS, ("TP", "FN", "FP", "AssA_sum"), strict=True):
        np.testing.assert_allclose(parts[key].sum(0), whole[source], rtol=1e-12, atol=1e-12)
        assert parts[key].shape == (seq.num_frames, len(whole["alpha"]))


def test_units_are_json_numbers(real_run: dict, tmp_path: Path) -> None:
    """metrics.json holds plain lists (written and read back unchanged)."""
    path = tmp_path / "m.json"
    path.write_text(json.dumps({k: real_run[k] for k in ("per_scene_sums", "per_block")}))
    assert json.loads(path.read_text())["per_scene_sums"] == real_run["per_scene_sums"]


def test_per_scene_results_of_a_real_run_add_up(real_run: dict) -> None:
    """Real detections without tracking (hundreds of CLEAR switches): each scene's counts sum to the run's."""
    rows = real_run["per_scene"]
    assert [r["sequence"] for r in rows] == real_run["per_scene_sums"]["sequence"] == [0, 3]
    for key in ("n_gt", "fp", "fn", "clear_id_switches"):
        assert sum(r[key] for r in rows) == real_run[key], key
    assert real_run["clear_id_switches"] > 100
    assert [r["mota"] for r in rows] == [recombine({k: [v[i]] for k, v in real_run["per_scene_sums"].items()
                                                    if k != "note"}, "mota") for i in range(2)]
