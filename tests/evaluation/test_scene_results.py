"""Per-scene results (metrics["per_scene"]) and the CLEAR ID-switch curve (curves.csv "clear_id_switches")."""

from __future__ import annotations

import math

import numpy as np
import pytest
from evaluation_cases import CALIB, car, ground_truth, table

from framework.evaluation.clear_curve import clear_switches_at
from framework.evaluation.evaluate import SceneData, _standard_inputs, evaluate_scenes
from framework.evaluation.metrics import clear_metrics
from framework.evaluation.prepare import EvalParams, FrameMatches
from framework.evaluation.scene_results import SCENE_KEYS, per_scene_console, per_scene_markdown

# Two scored cars for three frames; car 11 is followed by track 2 (0.8), then by track 3 (0.4: a CLEAR
# switch only when τ ≤ 0.4); frame 1 has a false positive (track 4, 0.5).
LABELS = {f: ground_truth(f, [10, 11], [car(15, 2), car(20, -3)]) for f in range(3)}
ESTIMATES = table([
    (0, 1, car(15.1, 2.0), 0.9), (0, 2, car(20.0, -3.1), 0.8),
    (1, 1, car(15.0, 2.1), 0.9), (1, 3, car(20.2, -3.0), 0.4), (1, 4, car(30.0, 0.0), 0.5),
    (2, 1, car(15.0, 2.0), 0.9),
])
# A second scene: car 20 alone, tracked by 5 then 6 (a switch at any τ ≤ 0.7), one false positive at 0.95.
LABELS_B = {f: ground_truth(f, [20], [car(12, 0)]) for f in range(4)}
ESTIMATES_B = table([
    (0, 5, car(12.0, 0.1), 0.9), (1, 5, car(12.1, 0.0), 0.9), (2, 6, car(12.0, 0.0), 0.7), (3, 6, car(12.0, 0.0), 0.7),
    (2, 9, car(35.0, 6.0), 0.95),
])


def _two_scenes(threshold: float | None = None) -> tuple[dict, object]:
    scenes = [SceneData(0, 0, 3, LABELS, CALIB, ESTIMATES), SceneData(4, 0, 4, LABELS_B, CALIB, ESTIMATES_B)]
    metrics, curves, _ = evaluate_scenes(scenes, EvalParams(), threshold=threshold)
    return metrics, curves


@pytest.mark.parametrize("threshold", [None, 0.0, 0.45, 0.75, math.inf])
def test_per_scene_counts_add_up_to_the_run(threshold: float | None) -> None:
    metrics, _ = _two_scenes(threshold)
    rows = metrics["per_scene"]
    assert [list(r) for r in rows] == [list(SCENE_KEYS)] * 2
    assert [(r["sequence"], r["first_frame"], r["end_frame"]) for r in rows] == [(0, 0, 3), (4, 0, 4)]
    assert all(isinstance(r[k], int) for r in rows for k in ("n_gt", "clear_id_switches", "fp", "fn"))
    assert all(isinstance(r[k], float) for r in rows for k in ("mota", "motp", "hota", "idf1"))
    for key, total in (("n_gt", "n_gt"), ("fp", "fp"), ("fn", "fn"), ("clear_id_switches", "clear_id_switches")):
        assert sum(r[key] for r in rows) == metrics[total], key
    assert [r["n_gt"] for r in rows] == [6, 4]


def test_the_two_scenes_have_their_own_numbers() -> None:
    metrics, _ = _two_scenes(threshold=0.0)  # everything kept
    first, second = metrics["per_scene"]
    assert first["clear_id_switches"] == 1 and second["clear_id_switches"] == 1
    assert first["fp"] == 1 and second["fp"] == 1
    assert first["mota"] == pytest.approx(100 * (2 * 5 - 6 - 1) / 6)  # 5 TP of 6 kept, 1 switch (paper count)
    assert second["mota"] == pytest.approx(100 * (2 * 4 - 5 - 1) / 4)


@pytest.mark.parametrize("scene", [0, 1])
def test_a_one_scene_run_equals_its_scene_entry(scene: int) -> None:
    data = [SceneData(0, 0, 3, LABELS, CALIB, ESTIMATES), SceneData(4, 0, 4, LABELS_B, CALIB, ESTIMATES_B)][scene]
    metrics, _, _ = evaluate_scenes([data], EvalParams())
    (row,) = metrics["per_scene"]
    for key in ("mota", "hota", "idf1", "clear_id_switches", "fp", "fn", "n_gt"):
        assert row[key] == metrics[key], key
    assert row["motp"] == pytest.approx(metrics["motp"], abs=1e-9)


def test_markdown_and_console_tables_end_with_the_run_totals() -> None:
    metrics, _ = _two_scenes(threshold=0.0)
    text = per_scene_markdown(metrics)
    total = text.splitlines()[4]
    assert total.startswith("| **all** |")
    assert f"| {metrics['n_gt']} | {metrics['mota']:.1f} |" in total and total.endswith(
        f"| {metrics['clear_id_switches']} | {metrics['fp']} | {metrics['fn']} |")
    console = per_scene_console(metrics).splitlines()
    assert len(console) == 4 and console[1].split()[0] == "0000" and console[3].split()[:2] == ["all", "10"]
    assert per_scene_console({"mota": 1.0}) == ""  # a run written before per-scene results: nothing to print


def test_clear_switch_curve_counts_clear_switches_at_its_thresholds() -> None:
    metrics, curves = _two_scenes()
    sampled = curves.dropna(subset=["clear_id_switches"])
    assert len(sampled) >= 2 and curves["threshold"].iloc[-1] in sampled["threshold"].tolist()
    for thr, ids in zip(sampled["threshold"], sampled["clear_id_switches"], strict=True):
        # scene 0 switches only when track 3 (0.4) is kept, scene 4 whenever track 6 (0.7) is
        assert ids == (thr <= 0.4) + (thr <= 0.7), thr
    best = curves.index[curves["threshold"] == metrics["threshold"]]
    assert curves.loc[best, "clear_id_switches"].tolist() == [metrics["clear_id_switches"]]
    # the paper's previous-frame count is unchanged beside it
    assert curves["id_switches"].dtype.kind == "i"



def _random_frames(rng: np.random.Generator, n_frames: int) -> list[FrameMatches]:
    """Frames with crowded pairs (several GT over one estimate and back), ignored estimates, empty frames."""
    frames = []
    for f in range(n_frames):
        n_gt, n_est = int(rng.integers(0, 4)), int(rng.integers(0, 5))
        gt = rng.choice(6, size=n_gt, replace=False).astype(np.int64)
        trk = rng.choice(9, size=n_est, replace=False).astype(np.int64)
        iou = rng.random((n_gt, n_est)) * (rng.random((n_gt, n_est)) < 0.7)
        zeros = np.zeros(n_est)
        frames.append(FrameMatches(f, trk, np.round(rng.random(n_est), 1), np.full(n_est, -1), zeros,
                                   zeros.astype(bool), rng.random(n_est) < 0.1, gt, iou))
    return frames


@pytest.mark.parametrize("seed", range(8))
def test_the_fast_clear_count_is_clear_metrics_count(seed: int) -> None:
    """clear_switches_at counts exactly what clear_metrics counts on the same kept estimates, at every threshold."""
    rng = np.random.default_rng(seed)
    scenes = [_random_frames(rng, int(rng.integers(5, 40))) for _ in range(3)]
    thresholds = [1.0, 0.9, 0.7, 0.5, 0.3, 0.1, 0.0]
    fast = clear_switches_at(scenes, thresholds, 0.3).tolist()
    slow = [sum(clear_metrics(_standard_inputs(m, t), 0.3)["IDSW"] for m in scenes) for t in thresholds]
    assert fast == slow
    assert max(slow) > 0  # the random frames do switch ids, so the comparison means something
