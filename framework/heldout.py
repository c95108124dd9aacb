"""Held-out tuning: every value chosen to make a row score well is chosen on scenes 10–20, never on 0–9.

The paper reports each tracker at the best estimate-score threshold *on the test scenes* and applies a
detection cutoff that was found to help one row ("w/o genuity" ignores detections with p ≤ 0.15, the
authors' note). Both are choices made where the result is measured. This module makes them on the
training scenes (``dataset.scenes=train``: sequences 10–20, which no table ever scores) and applies them
unchanged to the paper's scenes 0–9:

**Reporting threshold** (:func:`heldout_threshold`, used by :mod:`framework.reports.paper_table`). Each row
of ``+experiment=paper_table`` also runs on scenes 10–20 (the experiment sweeps
``dataset.scenes: paper,train``). The row's held-out threshold τ is the best threshold of that train run
(its ``metrics.json["threshold"]``, the argmax of its own MOTA sweep), and the row's held-out MOTA is the
test run re-scored at τ from its written estimates (:func:`heldout_metrics`, via
:func:`framework.evaluation.evaluate.rescore_at`): every number, including the per-scene counts behind the
bootstrap interval, is then measured at a threshold the test scenes did not choose. The test run's own
curves give the same MOTA (:func:`mota_at_threshold`); the re-scoring adds HOTA and the intervals.

The detection cutoff (``mode=tune``) is :mod:`framework.tune`; the rows both read are :mod:`framework.rows`.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from framework.io import atomic_write_text
from framework.kitti.layout import TRAIN_SEQUENCES

#: Metrics kept from a held-out re-scoring (what the tables and the bootstrap read).
HELDOUT_KEYS = ("mota", "motp", "hota", "deta", "assa", "idf1", "clear_mota", "clear_id_switches", "id_switches",
                "recall", "precision", "threshold", "threshold_policy", "tp", "fp", "fn", "n_gt", "per_scene",
                "per_scene_sums", "per_block")


# --------------------------------------------------------------------------------------------------
# The reporting threshold, chosen on scenes 10-20


def is_train_run(metrics: dict) -> bool:
    """Whether a run scored exactly the training scenes (``dataset.scenes=train``: sequences 10–20, whole)."""
    scenes = metrics.get("scenes") or []
    try:
        return [int(s[0]) for s in scenes] == list(TRAIN_SEQUENCES) and all(int(s[1]) == 0 for s in scenes)
    except (TypeError, ValueError, IndexError):
        return False


#: The parts of a run's resolved ``metrics["config"]`` that must agree for a train run to stand for a test run.
SAME_SETTING = ("detector", "tracker", "eval", "seed", "lidar", "dataset_root")


def same_setting(a: dict, b: dict) -> bool:
    """Whether two runs ran the same detector, tracker, evaluation and seed (their scenes may differ)."""
    ca, cb = a.get("config"), b.get("config")
    if not isinstance(ca, dict) or not isinstance(cb, dict):
        return False
    return all(ca.get(k) == cb.get(k) for k in SAME_SETTING) and a.get("detector") == b.get("detector") \
        and a.get("tracker") == b.get("tracker")


def _written_at(run_dir: Path) -> float:
    try:
        return (Path(run_dir) / "metrics.json").stat().st_mtime
    except OSError:
        return 0.0


def train_run_of(metrics: dict, runs: Sequence[tuple[Path, dict]]) -> tuple[Path, dict] | None:
    """The latest finished train run (newest ``metrics.json``) of the same setting as the test run ``metrics``.

    Same setting: the resolved detector, tracker, evaluation, seed, lidar and dataset root of both runs'
    ``metrics["config"]`` agree (:data:`SAME_SETTING`), so a train run stands for its test run whatever
    directory either was written to; only scenes 10–20 on the embedded data count.
    """
    found = [(d, m) for d, m in runs if is_train_run(m) and same_setting(m, metrics)
             and m.get("data", {}).get("embedded") is True]
    return max(found, key=lambda run: _written_at(run[0])) if found else None


def pairs_with(run_dir: Path, runs: Sequence[tuple[Path, dict]]) -> list[tuple[Path, float]]:
    """The (test run, held-out threshold) pairs that the finished run ``run_dir`` completes.

    A test run pairs with its latest train run (:func:`train_run_of`); a train run with every test run whose
    latest train run it is. What :mod:`framework.reports.paper_table` will re-score, known as soon as both
    runs of a pair exist, so a multirun can re-score in its parallel workers instead of at its serial end.
    """
    run_dir = Path(run_dir).resolve()
    by_dir = {Path(d).resolve(): m for d, m in runs}
    metrics = by_dir.get(run_dir)
    if metrics is None:
        return []
    if not is_train_run(metrics):
        found = train_run_of(metrics, runs)
        return [] if found is None else [(run_dir, heldout_threshold(found[1]))]
    pairs = []
    for test_dir, test in by_dir.items():
        if not is_train_run(test) and same_setting(test, metrics):
            found = train_run_of(test, runs)
            if found is not None and Path(found[0]).resolve() == run_dir:
                pairs.append((test_dir, heldout_threshold(metrics)))
    return pairs


def heldout_threshold(train_metrics: dict) -> float:
    """The reporting threshold chosen on scenes 10–20: the train run's best threshold.

    It reads nothing but the train run. A train run whose best is reporting nothing (no threshold gives a
    positive MOTA, ``tp = fp = 0``) gives ``inf``: keep nothing on the test scenes either.
    """
    if int(train_metrics.get("tp", 0)) + int(train_metrics.get("fp", 0)) == 0:
        return math.inf
    return float(train_metrics["threshold"])


def mota_at_threshold(curves: pd.DataFrame, threshold: float) -> float:
    """MOTA (%) of a run's ``curves.csv`` at a fixed threshold (0 when no estimate scores that high).

    The sweep has one row per distinct score; the row with the smallest threshold ≥ ``threshold`` keeps
    exactly the estimates scoring ≥ ``threshold`` (:func:`framework.evaluation.evaluate.operating_point_at`).
    """
    above = curves[curves["threshold"] >= threshold]
    if above.empty:
        return 0.0
    return 100.0 * float(above.sort_values("threshold", kind="stable").iloc[0]["mota"])


def heldout_metrics(run_dir: Path, threshold: float, cache_dir: Path | None = None) -> dict:
    """The test run ``run_dir`` re-scored at ``threshold`` (:data:`HELDOUT_KEYS` of
    :func:`~framework.evaluation.evaluate.rescore_at`), cached in ``cache_dir``.

    A cache entry is reused only for the same threshold and a byte-identical ``metrics.json`` of the run (a
    rerun rewrites it); a cache that cannot be written is skipped.
    """
    from framework.evaluation.evaluate import rescore_at

    run_dir = Path(run_dir)
    key = {"threshold": repr(float(threshold)),
           "metrics_sha256": hashlib.sha256((run_dir / "metrics.json").read_bytes()).hexdigest()}
    path = None
    if cache_dir is not None:
        name = hashlib.sha256(str(run_dir.resolve()).encode()).hexdigest()[:16]
        path = Path(cache_dir) / f"{run_dir.name[:80]}-{name}.json"
        try:
            cached = json.loads(path.read_text())
            if cached.get("key") == key:
                return cached["metrics"]
        except (OSError, ValueError, AttributeError):
            pass
    metrics = {k: v for k, v in rescore_at(run_dir, threshold).items() if k in HELDOUT_KEYS}
    if path is not None:
        with contextlib.suppress(OSError):  # a read-only results folder: no cache, same numbers
            atomic_write_text(path, json.dumps({"run_dir": str(run_dir), "key": key, "metrics": metrics}) + "\n")
    return metrics
