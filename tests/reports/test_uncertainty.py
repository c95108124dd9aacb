"""Bootstrap intervals, paired differences and verdicts (framework.reports.uncertainty), on constructed counts."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from framework.evaluation.units import BLOCK_FRAMES, HOTA_FIELDS, recombine
from framework.reports import paper_table, real_vs_sim, tables
from framework.reports.tables import PAPER_SCENES
from framework.reports.uncertainty import (
    CONTRADICTED,
    NOT_SIGNIFICANT,
    SUPPORTED,
    bootstrap_weights,
    interval,
    paired_difference,
    verdict,
)

N_GT = [830] * 9 + [837]  # sums to the paper's 8307


def run(mota_per_scene: list[float], n_gt: list[int] = N_GT, hota: bool = True) -> dict:
    """A metrics dict whose scenes have the given MOTA (FN and FP split evenly, no switch), with HOTA sums."""
    n = np.asarray(n_gt)
    errors = np.round(n * (1 - np.asarray(mota_per_scene) / 100)).astype(int)
    fp = errors // 2
    tp = n - (errors - fp)
    units = {"sequence": list(range(len(n))), "first_frame": [0] * len(n), "end_frame": [100] * len(n),
             "n_gt": n.tolist(), "tp": tp.tolist(), "fp": fp.tolist(), "fn": (n - tp).tolist(), "ids": [0] * len(n)}
    if hota:
        alphas = 19
        units.update({"hota_tp": np.repeat(tp[:, None], alphas, 1).tolist(),
                      "hota_fn": np.repeat((n - tp)[:, None], alphas, 1).tolist(),
                      "hota_fp": np.repeat(fp[:, None], alphas, 1).tolist(),
                      "hota_assa_sum": np.repeat(0.9 * tp[:, None], alphas, 1).astype(float).tolist()})
    metrics = {"per_scene": units, "mota": recombine(units, "mota"), "n_gt": int(n.sum())}
    if hota:
        metrics["hota"] = recombine(units, "hota")
    return metrics


def one_scene(tp: list[int], fp: list[int], n_gt: list[int]) -> dict:
    """A single-scene metrics dict with the given per-block counts (blocks of BLOCK_FRAMES frames)."""
    k = len(tp)
    blocks = {"block_frames": BLOCK_FRAMES, "sequence": [0] * k, "first_frame": [BLOCK_FRAMES * i for i in range(k)],
              "end_frame": [BLOCK_FRAMES * (i + 1) for i in range(k)], "n_gt": n_gt, "tp": tp, "fp": fp,
              "fn": [n - t for n, t in zip(n_gt, tp, strict=True)], "ids": [0] * k}
    scene = {key: [sum(v)] if isinstance(v, list) else v for key, v in blocks.items() if key != "block_frames"}
    scene.update({"first_frame": [0], "end_frame": [BLOCK_FRAMES * k]})
    return {"per_scene": scene, "per_block": blocks, "mota": recombine(blocks, "mota"), "n_gt": sum(n_gt)}


SCENES = [86.0, 84.0, 91.0, 85.0, 81.0, 84.0, 93.0, 88.0, 94.0, 86.0]


def test_interval_is_deterministic_and_contains_the_estimate() -> None:
    m = run(SCENES)
    first, again = interval(m, "mota"), interval(m, "mota")
    assert first == again
    assert interval(m, "mota", seed=1) != first
    for key in ("mota", "hota"):
        ci = interval(m, key)
        assert ci.low < ci.estimate < ci.high and ci.units == "scenes" and ci.n_units == 10
    assert min(SCENES) < first.low and first.high < max(SCENES)


def test_bootstrap_weights_resample_each_stratum_in_full() -> None:
    strata = np.array([0, 0, 0, 1, 1, 2])
    w = bootstrap_weights(strata, n_boot=500, seed=3)
    assert w.shape == (500, 6) and w.dtype == np.int64
    assert np.all(w[:, :3].sum(1) == 3) and np.all(w[:, 3:5].sum(1) == 2) and np.all(w[:, 5] == 1)
    np.testing.assert_array_equal(w, bootstrap_weights(strata, n_boot=500, seed=3))


def test_a_paired_difference_of_a_run_with_itself_is_exactly_zero() -> None:
    m = run(SCENES)
    for key in ("mota", "hota"):
        d = paired_difference(m, m, key)
        assert (d.estimate, d.low, d.high, d.verdict) == (0.0, 0.0, 0.0, NOT_SIGNIFICANT)


def test_pairing_removes_the_shared_scene_difficulty() -> None:
    """B is A minus 1 point in every scene: unpaired intervals overlap widely, the paired one is tight around +1."""
    a, b = run(SCENES), run([s - 1.0 for s in SCENES])
    d = paired_difference(a, b, "mota")
    assert d.verdict == SUPPORTED and 0.8 < d.low <= d.estimate <= d.high < 1.2
    assert interval(b, "mota").high > interval(a, "mota").low  # the separate intervals cannot tell them apart


def test_verdicts_on_constructed_counts() -> None:
    a = run(SCENES)
    better = run([s - 3.0 for s in SCENES])
    mixed = run([s + (2.0 if i % 2 else -2.0) for i, s in enumerate(SCENES)])
    assert paired_difference(a, better, "mota", claimed_sign=1).verdict == SUPPORTED
    assert paired_difference(a, better, "mota", claimed_sign=-1).verdict == CONTRADICTED
    assert paired_difference(better, a, "mota", claimed_sign=1).verdict == CONTRADICTED
    assert paired_difference(a, better, "mota", claimed_sign=0).verdict == CONTRADICTED  # an effect where none claimed
    assert paired_difference(a, mixed, "mota", claimed_sign=1).verdict == NOT_SIGNIFICANT
    assert paired_difference(a, mixed, "mota", claimed_sign=0).verdict == NOT_SIGNIFICANT


@pytest.mark.parametrize(("low", "high", "sign", "expected"), [
    (0.1, 2.0, 1, SUPPORTED), (-2.0, -0.1, 1, CONTRADICTED), (-0.1, 2.0, 1, NOT_SIGNIFICANT),
    (-2.0, -0.1, -1, SUPPORTED), (0.1, 2.0, -1, CONTRADICTED), (0.0, 0.0, 1, NOT_SIGNIFICANT),
    (0.1, 2.0, 0, CONTRADICTED), (-2.0, -0.1, 0, CONTRADICTED), (-1.0, 1.0, 0, NOT_SIGNIFICANT),
])
def test_verdict(low: float, high: float, sign: int, expected: str) -> None:
    assert verdict(low, high, sign) == expected


def test_no_counts_or_other_units_give_no_interval() -> None:
    old = {"mota": 86.7, "hota": 78.6}  # a metrics.json from before per-unit counts
    assert interval(old, "mota") is None and paired_difference(old, run(SCENES), "mota") is None
    other = run(SCENES)
    other["per_scene"]["end_frame"] = [99] * 10  # other frames: not the same units, no pairing
    assert paired_difference(run(SCENES), other, "mota") is None
    assert interval(run(SCENES, hota=False), "hota") is None
    with pytest.raises(ValueError, match="no interval"):
        interval(run(SCENES), "idf1")


def test_a_single_scene_resamples_blocks_within_has_ground_truth_strata() -> None:
    """Scene-0-like: half the blocks hold no scored car but false positives. No resample loses all the ground truth."""
    n_gt = [0] * 8 + [20, 25, 30, 35, 40, 20, 15, 10]
    tp = [0] * 8 + [18, 22, 29, 30, 38, 19, 12, 9]
    m = one_scene(tp, [3, 5, 0, 4, 0, 2, 1, 0] + [1] * 8, n_gt)
    ci = interval(m, "mota")
    assert ci.units == "blocks" and ci.n_units == 16
    assert -50 < ci.low < ci.estimate < ci.high <= 100
    same = paired_difference(m, m, "mota")
    assert (same.low, same.high) == (0.0, 0.0)


def _write(path: Path, metrics: dict) -> None:
    path.mkdir(parents=True, exist_ok=True)
    (path / "metrics.json").write_text(json.dumps(metrics))


def _paper_run(detector: str, tracker: str, variant: str, mota: list[float] | None) -> dict:
    m = run(mota) if mota is not None else {"mota": 86.7, "hota": 78.6, "n_gt": 8307}  # None: no per-unit counts
    return {**m, "detector": detector, "tracker": tracker, "variant": variant, "scenes": PAPER_SCENES,
            "data": {"embedded": True}, "motp": 86.0, "id_switches": 0, "clear_id_switches": 2}


def _pointrcnn_block(results: Path, genuity_drop: float, with_counts: bool = True) -> None:
    rows = {("pdfmht", ""): 0.0, ("pdfmht", "genuity=false"): genuity_drop, ("pdfmht", "detectability=false"): 0.0,
            ("ab3dmot", ""): 3.0}
    for (tracker, variant), drop in rows.items():
        mota = [s - drop + (0.3 * (i % 3 - 1) if drop else 0.0) for i, s in enumerate(SCENES)] if with_counts else None
        _write(results / "runs" / "pointrcnn" / f"{tracker}-{variant}", _paper_run("pointrcnn", tracker, variant, mota))


def test_paper_table_prints_intervals_verdicts_and_the_check(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.setattr(paper_table, "draw_figures", lambda runs, results_dir: None)
    _pointrcnn_block(tmp_path, genuity_drop=5.0)
    assert paper_table.main([str(tmp_path), "--check", "pointrcnn"]) == 0
    out = capsys.readouterr().out
    assert "## The paper's claimed differences" in out and "How to read it" in out
    assert "**supported**" in out and "**not significant**" in out and "missing run" in out  # other blocks: no runs
    assert "w/o Detectability: paper +0.2 (claims ≈ 0 (no effect)), ours +0.0 [+0.0, +0.0]: not significant" in out
    md = (tmp_path / "paper_table.md").read_text()
    row = next(line for line in md.splitlines() if line.startswith("| PointRCNN / PDFMHT |"))
    assert "[" in row.split("|")[3] and "[" in row.split("|")[5]  # MOTA and HOTA intervals
    assert (tmp_path / "paper_differences.csv").read_text().count("\n") == 1 + len(paper_table.CLAIMS)
    assert "Verdict" in (tmp_path / "paper_table.tex").read_text()


def test_the_check_fails_only_on_a_contradicted_claim(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.setattr(paper_table, "draw_figures", lambda runs, results_dir: None)
    _pointrcnn_block(tmp_path, genuity_drop=-2.0)  # w/o genuity now better in every scene
    assert paper_table.main([str(tmp_path), "--check", "pointrcnn"]) == 1
    captured = capsys.readouterr()
    assert "contradicts the paper's claim > 0" in captured.err and captured.err.count("REPRODUCTION FAILED") == 1


def test_runs_without_counts_show_no_interval_and_fail_the_check(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(paper_table, "draw_figures", lambda runs, results_dir: None)
    _pointrcnn_block(tmp_path, genuity_drop=5.0, with_counts=False)
    table = paper_table.build_paper_table(tmp_path)
    assert table["mota_low"].isna().all()
    lines = paper_table.to_markdown(table).splitlines()
    cells = next(line for line in lines if line.startswith("| PointRCNN / PDFMHT |")).split("|")
    assert not any("[" in cells[k] for k in (3, 5, 7))  # MOTA, HOTA and held-out MOTA: no interval
    failures = paper_table.check_gaps(table, "pointrcnn")
    assert len(failures) == 3 and all("no interval" in f for f in failures)
    report = tables.to_markdown(tables.build_table(tables.collect_runs(tmp_path), tmp_path))
    assert "86.7 |" in report and "86.7 [" not in report


def test_real_vs_sim_differences_are_paired_over_blocks(tmp_path: Path) -> None:
    n_gt = [0] * 10 + [17, 30, 40, 45, 50, 28]
    real = one_scene([0] * 10 + [16, 28, 38, 44, 47, 27], [0] * 16, n_gt)
    sim = one_scene([0] * 10 + [11, 25, 35, 40, 45, 22], [3, 5, 6, 2, 0, 0, 1, 0, 0, 0] + [0] * 6, n_gt)
    for kind, m in (("real", real), ("simulated", sim)):
        _write(tmp_path / "real_vs_sim" / "runs" / "voxeljones" / kind,
               {**m, "detector": "voxeljones", "tracker": "pdfmht", "scenes": [[0, 0, 160]], "row": "voxeljones-pdfmht",
                "data": {"lidar_per_scene": {"0": f"{kind} sweeps"}}, "motp": 75.0, "hota": math.nan, "recall": 0.9,
                "precision": 0.9, "detector_ms_per_frame": 10.0})
    table = real_vs_sim.build_table(tmp_path)
    (r,) = table.itertuples(index=False)
    assert r.mota_diff_low > 0 and r.mota_diff_low < r.mota_diff < r.mota_diff_high  # the simulator's FPs: real > sim
    assert math.isnan(r.hota_diff_low)  # no per-block HOTA sums in these constructed runs: no interval
    md = real_vs_sim.to_markdown(table)
    assert f"+{r.mota_diff:.1f} [+{r.mota_diff_low:.1f}, +{r.mota_diff_high:.1f}]" in md
    assert all(k not in real["per_block"] for k in HOTA_FIELDS)
