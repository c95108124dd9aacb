"""The paper's tracking table beside ours: ``results/paper_table.{md,csv,tex}`` and the CI gap check.

One row per row of the paper's Table II (``paper_values.csv``), in the paper's order, filled from the
finished runs on the paper's scenes (``metrics.json`` under ``results/``): paper MOTA, our MOTA and HOTA
each with its 95 % bootstrap interval over the ten scenes (:mod:`framework.reports.uncertainty`), MOTP, ID
switches (the paper's and CLEAR's) and a data column that says what the inputs were, so a stand-in can
never be read as the real detector. Rows without a run stay, with empty numbers; a run written before
per-unit counts existed shows its numbers without an interval.

A second table, "The paper's claimed differences" (also ``paper_differences.csv``), lists every ablation
difference the paper claims (:data:`CLAIMS`): the paper's difference, ours with its *paired* 95 % interval
(both runs resampled on the same scenes) and a verdict — supported, not significant or contradicted.

**Two thresholds.** Every row is shown at the paper's protocol — the best estimate-score threshold *on the
test scenes* (``metrics.json["threshold"]``) — and at the threshold chosen on the training scenes 10–20: the
best threshold of the same row's run with ``dataset.scenes=train`` (``+experiment=paper_table`` runs both),
applied unchanged to the test run's written estimates (:mod:`framework.tuning`). The second MOTA, its
interval and its paired differences are held-out numbers; the first is optimistic by construction (the
maximum over thresholds of a noisy curve). Rows ``<block>-cutoff_*`` (``python run.py mode=tune``) add each
row of a block with the detection cutoff chosen on scenes 10–20; their claims are the paper's, re-tested with
the same cutoff on both rows (named "…, both at cutoff c", not the paper's).

``python -m framework.reports.paper_table results --check pointrcnn`` prints every verdict of that block
and exits 1 only when a claimed difference is *contradicted* at the paper's protocol, a row is missing or
has no paired interval, a row did not score all :data:`PAPER_N_GT` objects, or a row has no run on scenes
10–20 to choose its threshold; CI runs it after the PointRCNN block.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from framework import tuning
from framework.errors import PersistBenchError
from framework.evaluation.units import BLOCK_FRAMES
from framework.experiments import CONF_ROW
from framework.io import atomic_write_text
from framework.reports.tables import (
    OLDER_CODE,
    build_table,
    collect_runs,
    draw_figures,
    is_current_code,
    lidar_label,
    paper_values,
)
from framework.reports.uncertainty import CONTRADICTED, N_BOOT, SEED, Interval, interval, paired_difference
from framework.tuning import RowConfig, row_configs, row_variant

#: Short data labels per detector; stand-ins are appended from each run's own provenance.
DATA_LABELS = {"pointrcnn": "real PointRCNN", "voxeljones": "VoxelJones BT630", "mono3d": "mono3d from RRC 2D",
               "monogrnet": "real MonoGRNet", "fusion": "mono3d from RRC 2D + 6-laser lidar"}
#: ``paper_row`` is the row's name as its ``conf/row`` file gives it (the paper's, plus what we changed, e.g.
#: "cutoff 0.15 (authors' note)"); ``paper_key`` the paper's own name (``paper_values.csv``), which
#: :data:`CLAIMS` use. ``threshold`` / ``mota``: the paper's protocol (best threshold on the test scenes);
#: ``heldout_*``: at ``heldout_threshold``, the best threshold of the row's run on scenes 10–20
#: (``train_run_dir``, whose own MOTA there is ``train_mota``).
COLUMNS = ["block", "paper_row", "paper_mota", "mota", "mota_low", "mota_high", "threshold", "heldout_mota",
           "heldout_mota_low", "heldout_mota_high", "heldout_threshold", "train_mota", "motp", "hota", "hota_low",
           "hota_high", "heldout_hota", "heldout_hota_low", "heldout_hota_high", "ci_units", "id_switches",
           "clear_id_switches", "n_gt", "data", "detector", "tracker", "variant", "paper_key", "row_kind", "run_dir",
           "train_run_dir"]
#: ``row_kind``: a row of the paper's table, a tuned-cutoff row (``conf/row/<block>-cutoff_*.yaml``) or a scene-0
#: real-against-simulated row.
PAPER, CUTOFF, SCENE0 = "paper", "cutoff", "scene 0"
DIFFERENCE_COLUMNS = ["block", "first", "second", "first_row", "second_row", "claim", "paper_diff", "mota_diff",
                      "mota_low", "mota_high", "verdict", "heldout_mota_diff", "heldout_mota_low", "heldout_mota_high",
                      "heldout_verdict", "hota_diff", "hota_low", "hota_high", "ci_units", "why", "paper_claim"]


@dataclass(frozen=True)
class Claim:
    """The paper claims ``MOTA(first) − MOTA(second)`` has sign ``sign`` (+1; 0: no effect); ``why`` quotes it.

    ``paper_pair`` names the paper's rows whose difference the paper reports, when ``first``/``second`` are not
    themselves paper rows (a claim re-tested on the tuned-cutoff rows, :func:`cutoff_claims`).
    """

    block: str
    first: str
    second: str
    sign: int
    why: str
    paper_pair: tuple[str, str] | None = None


#: Every ablation difference of the paper's Table II, with the sentence of the paper that claims it. The
#: verdicts (framework.reports.uncertainty.verdict) replace the fixed tolerance bands of earlier versions.
CLAIMS = (
    Claim("pointrcnn", "PointRCNN / PDFMHT", "PointRCNN / w/o Genuity", 1,
          "“Utilizing genuity in the tracker improves performance substantially”"),
    Claim("pointrcnn", "PointRCNN / PDFMHT", "PointRCNN / w/o Detectability", 0,
          "“The addition of a detectability feature is not shown to impact this tracker and detector”"),
    Claim("pointrcnn", "PointRCNN / PDFMHT", "PointRCNN / AB3DMOT", 1,
          "AB3DMOT's rules “are shown to perform poorly compared to the probabilistic model used in PDFMHT”"),
    Claim("voxeljones", "Voxel Jones / PDFMHT", "Voxel Jones / w/o Genuity", 1,
          "“again highly improved by adding persistent false object reasoning”"),
    Claim("voxeljones", "Voxel Jones / PDFMHT", "Voxel Jones / w/o Detectability", 1,
          "“Detectability improves performance in a few instances, unlike for the strong detector”"),
    Claim("voxeljones", "Voxel Jones / PDFMHT", "Voxel Jones / subselect environment", 1,
          "subselecting costs “only a minor performance penalty”"),
    Claim("monogrnet", "MonoGRNet + sparse lidar / PDFMHT", "MonoGRNet + sparse lidar / w/o Genuity", 1,
          "without genuity the fused tracker is “less accurate than a tracker using only the MonoGRNet detections”"),
    Claim("monogrnet", "MonoGRNet + sparse lidar / PDFMHT", "MonoGRNet + sparse lidar / w/o Detectability", 1,
          "Table II only; the text does not discuss it"),
    Claim("monogrnet", "MonoGRNet + sparse lidar / PDFMHT", "MonoGRNet / PDFMHT", 1,
          "“With genuity reasoning, the fusion of detector models is shown to improve upon the MonoGRNet-only "
          "tracker”"),
)
CLAIM_TEXT = {1: "> 0", -1: "< 0", 0: "≈ 0 (no effect)"}
#: Scored ground-truth objects of the paper's scenes (our evaluation of SPEC §2): every row must see them all.
PAPER_N_GT = 8307


def _data_label(metrics: dict) -> str:
    label = DATA_LABELS.get(metrics["detector"], metrics["detector"])
    data = metrics.get("data", {})
    stand_ins = data.get("stand_ins", [])
    lidar = lidar_label(data).replace(" [STAND-IN]", "")
    if lidar:
        label += f", {lidar}"
    return label + (" [stand-in]" if stand_ins else "") + ("" if is_current_code(metrics) else OLDER_CODE)


def _with_intervals(row: dict, metrics: dict) -> dict:
    """``row`` plus the 95 % intervals of MOTA and HOTA (empty for a run without per-unit counts)."""
    for key in ("mota", "hota"):
        ci = interval(metrics, key) if metrics else None
        row[f"{key}_low"], row[f"{key}_high"] = (ci.low, ci.high) if ci else (math.nan, math.nan)
        if ci:
            row["ci_units"] = f"{ci.n_units} {ci.units}"
    return row


def _without_split(variant: object) -> str:
    """A run's variant without its ``dataset.scenes=…`` item (the paper-table grid sweeps ``paper,train``)."""
    items = [] if not isinstance(variant, str) or not variant else variant.split(",")
    return ",".join(i for i in items if not i.startswith("dataset.scenes="))


def _block_of(detector: str) -> str:
    return detector if detector not in ("mono3d", "monogrnet", "fusion") else "monogrnet"


class _Rows:
    """The row configs by (detector, tracker, variant); cutoff rows by the row they apply to."""

    def __init__(self, configs: list[RowConfig]) -> None:
        from framework.plugins import build_registry

        registry = build_registry()
        self.by_key: dict[tuple[str, str, str], RowConfig] = {}
        self.key_of: dict[str, tuple[str, str, str]] = {}
        for row in configs:
            key = (row.detector, row.tracker, row_variant(row, registry))
            self.key_of[row.name] = key
            if not row.base:  # a cutoff equal to the detector's own cut makes a row identical to its base
                self.by_key.setdefault(key, row)
        self.cutoff_rows = [r for r in configs if r.base]
        self.names = {r.name: r for r in configs}


def _heldout(row: dict, results_dir: Path, run_dir: Path, m: dict, runs: list[tuple[Path, dict]],
             rescore: bool) -> dict | None:
    """Fill the held-out columns of ``row`` (the test run ``m`` at the threshold of its train run); its metrics.

    The threshold comes from the train run alone (:func:`framework.tuning.heldout_threshold`). The test run is
    re-scored at it (:func:`framework.tuning.heldout_metrics`, cached in ``<results>/heldout/``); without its
    estimates, or with ``rescore=False``, the MOTA is read from its ``curves.csv`` and has no interval.
    """
    found = tuning.train_run_of(m, runs)
    if found is None:
        return None
    train_dir, train = found
    threshold = tuning.heldout_threshold(train)
    row.update({"heldout_threshold": threshold, "train_mota": float(train.get("mota", math.nan)),
                "train_run_dir": _relative(train_dir, results_dir)})
    metrics = None
    if rescore:
        try:
            metrics = tuning.heldout_metrics(run_dir, threshold, results_dir / "heldout")
        except (PersistBenchError, OSError, KeyError, TypeError, ValueError):
            metrics = None  # no estimates to re-score: the curves still give the number
    if metrics is None:
        with contextlib.suppress(OSError, KeyError, ValueError, pd.errors.ParserError):  # no curves: no number
            row["heldout_mota"] = tuning.mota_at_threshold(pd.read_csv(run_dir / "curves.csv"), threshold)
        return None
    row["heldout_mota"], row["heldout_hota"] = metrics["mota"], metrics.get("hota", math.nan)
    for key in ("mota", "hota"):
        ci = interval(metrics, key)
        row[f"heldout_{key}_low"], row[f"heldout_{key}_high"] = (ci.low, ci.high) if ci else (math.nan, math.nan)
    return metrics


def _written_at(run_dir: Path) -> float:
    """When a run's ``metrics.json`` was written (0 if unreadable): the latest of equivalent runs wins.

    Runs of one (detector, tracker, variant) can sit in several directories (a command-line run and the
    grid's ``…-dataset.scenes=paper``, or one written before per-scene counts existed); the newest is the
    one the current code produced.
    """
    try:
        return (run_dir / "metrics.json").stat().st_mtime
    except OSError:
        return 0.0


def _relative(path: Path, results_dir: Path) -> str:
    return str(path.relative_to(results_dir)) if path.is_relative_to(results_dir) else str(path)


def build_paper_table(results_dir: Path, rescore: bool = True) -> pd.DataFrame:
    """The paper's rows, each with the latest finished run of its (detector, tracker, variant) on the paper scenes.

    Each row also gets its held-out numbers (:func:`_heldout`): the test run at the best threshold of the
    same setting's run on scenes 10–20. After each block's paper rows come its tuned-cutoff rows
    (``conf/row/<block>-cutoff_*.yaml``). ``table.attrs["differences"]`` holds :func:`build_differences`
    of the same runs (records of :data:`DIFFERENCE_COLUMNS`), which :func:`to_markdown`, :func:`to_latex` and
    :func:`check_gaps` read. ``rescore=False`` reads held-out MOTA from the test runs' curves only (no interval).
    """
    results_dir = Path(results_dir)
    runs = collect_runs(results_dir)
    metrics_of = {_relative(p, results_dir): m for p, m in runs}
    ours = build_table(runs, results_dir)
    ours["variant"] = ours["variant"].map(_without_split)
    # Only runs on the paper's scenes whose inputs are the unmodified embedded data stand beside the paper.
    ours = ours[(ours["scenes"] == "paper") & ours["embedded"].astype(bool)]
    configs = _Rows(row_configs())
    rows: dict[str, dict] = {}
    metrics_by_row: dict[str, dict] = {}
    heldout_by_row: dict[str, dict] = {}

    def fill(row: dict, key: tuple[str, str, str]) -> None:
        found = ours[(ours["detector"] == key[0]) & (ours["tracker"] == key[1]) & (ours["variant"] == key[2])]
        if not len(found):
            return
        run = found.iloc[int(np.argmax([_written_at(results_dir / d) for d in found["run_dir"]]))]
        m = metrics_of.get(run["run_dir"], {})
        row.update({k: run[k] for k in ("mota", "motp", "hota", "id_switches", "clear_id_switches", "n_gt",
                                        "threshold", "run_dir")})
        row["data"] = _data_label(m) if m else run["data"]
        _with_intervals(row, m)
        metrics_by_row[row["paper_key"]] = m
        if m:
            held = _heldout(row, results_dir, results_dir / run["run_dir"], m, runs, rescore)
            if held is not None:
                heldout_by_row[row["paper_key"]] = held

    paper_order = {(p.detector, p.tracker, p.variant): i for i, p in enumerate(paper_values().itertuples())}

    def add_cutoff_rows(block: str) -> None:
        """The block's tuned-cutoff rows, in the order of the paper rows they apply the cutoff to."""
        cut_rows = [c for c in configs.cutoff_rows if c.block == block]
        for cut in sorted(cut_rows, key=lambda c: paper_order.get(configs.key_of.get(c.base, ("", "", "")), 999)):
            key = configs.key_of[cut.name]
            row = {"block": block, "paper_row": cut.paper_row, "paper_key": cut.paper_row, "row_kind": CUTOFF,
                   "paper_mota": float("nan"), "detector": key[0], "tracker": key[1], "variant": key[2],
                   "mota": float("nan"), "data": cut.data}
            fill(row, key)
            rows[cut.paper_row] = row

    block = None
    for paper in paper_values().itertuples(index=False):
        key = (paper.detector, paper.tracker, paper.variant)
        name = paper.paper_row.split(" (ours")[0]  # the mono3d stand-in fills the MonoGRNet row
        if block is not None and _block_of(paper.detector) != block:
            add_cutoff_rows(block)
        block = _block_of(paper.detector)
        if name in rows and not pd.isna(rows[name]["mota"]):
            continue
        config = configs.by_key.get(key)
        row = {"block": block, "paper_row": config.paper_row if config else name, "paper_key": name, "row_kind": PAPER,
               "paper_mota": paper.paper_mota, "detector": key[0], "tracker": key[1], "variant": key[2],
               "mota": float("nan")}
        fill(row, key)
        rows[name] = row
        rows.update(_scene0_rows(results_dir, paper.detector, paper.tracker, paper.variant, name, row["block"],
                                 row["paper_row"]))
    if block is not None:
        add_cutoff_rows(block)
    table = pd.DataFrame(list(rows.values()), columns=COLUMNS)
    claims = CLAIMS + tuple(c for c in cutoff_claims(configs) if c.first in metrics_by_row and c.second in
                            metrics_by_row)  # a re-test is listed once both tuned rows have run
    table.attrs["differences"] = build_differences(table, metrics_by_row, heldout_by_row, claims).to_dict("records")
    return table


def cutoff_claims(configs: _Rows) -> tuple[Claim, ...]:
    """Each claim of :data:`CLAIMS` again, between the two rows' tuned-cutoff versions, where both exist."""
    by_paper_key: dict[str, RowConfig] = {}
    paper = paper_values()
    names = {(p.detector, p.tracker, p.variant): p.paper_row.split(" (ours")[0] for p in paper.itertuples()}
    for cut in configs.cutoff_rows:
        base = configs.names.get(cut.base)
        if base is not None and configs.key_of[base.name] in names:
            by_paper_key[names[configs.key_of[base.name]]] = cut
    out = []
    for claim in CLAIMS:
        first, second = by_paper_key.get(claim.first), by_paper_key.get(claim.second)
        if first is not None and second is not None:
            out.append(Claim(claim.block, first.paper_row, second.paper_row, claim.sign,
                             "not the paper's: its claim re-tested with the same cutoff on both rows",
                             paper_pair=(claim.first, claim.second)))
    return tuple(out)


def build_differences(table: pd.DataFrame, metrics_by_row: dict[str, dict],
                      heldout_by_row: dict[str, dict] | None = None, claims: tuple[Claim, ...] = CLAIMS
                      ) -> pd.DataFrame:
    """One row per claim: the paper's MOTA difference, ours with its paired interval and a verdict, at both
    thresholds (the paper's protocol and the one chosen on scenes 10–20, from ``heldout_by_row``).

    Runs are looked up by the table's ``paper_key`` (the paper's row names; ``paper_row`` when the table has
    no ``paper_key``). The HOTA difference and its paired interval stand beside it (the paper reports no
    HOTA, so no verdict). A claim whose runs are missing, or have no per-unit counts, or were scored on
    different units, has an empty interval and the verdict "no interval".
    """
    keys = table["paper_key"] if "paper_key" in table else table["paper_row"]
    paper = dict(zip(keys, table["paper_mota"], strict=True))
    label = dict(zip(keys, table["paper_row"], strict=True))
    heldout_by_row = heldout_by_row or {}
    out = []
    for claim in claims:
        a, b = metrics_by_row.get(claim.first), metrics_by_row.get(claim.second)
        pair = claim.paper_pair or (claim.first, claim.second)
        record = {"block": claim.block, "first": claim.first, "second": claim.second,
                  "first_row": label.get(claim.first, claim.first), "second_row": label.get(claim.second, claim.second),
                  "claim": CLAIM_TEXT[claim.sign], "paper_claim": claim.paper_pair is None,
                  "paper_diff": paper.get(pair[0], math.nan) - paper.get(pair[1], math.nan),
                  "why": claim.why, "verdict": "missing run" if a is None or b is None else "no interval",
                  "ci_units": ""}
        for key in ("mota", "hota"):
            diff = paired_difference(a, b, key, claim.sign) if a is not None and b is not None else None
            record[f"{key}_diff"] = (float(a.get(key, math.nan)) - float(b.get(key, math.nan))
                                     if a is not None and b is not None else math.nan)
            record[f"{key}_low"], record[f"{key}_high"] = (diff.low, diff.high) if diff else (math.nan, math.nan)
            if diff and key == "mota":
                record["verdict"], record["ci_units"] = diff.verdict, f"{diff.n_units} {diff.units}"
        ha, hb = heldout_by_row.get(claim.first), heldout_by_row.get(claim.second)
        held = paired_difference(ha, hb, "mota", claim.sign) if ha is not None and hb is not None else None
        record["heldout_mota_diff"] = float(ha["mota"]) - float(hb["mota"]) if held else math.nan
        record["heldout_mota_low"], record["heldout_mota_high"] = (held.low, held.high) if held else (math.nan,
                                                                                                        math.nan)
        record["heldout_verdict"] = held.verdict if held else ("missing run" if a is None or b is None
                                                               else "no train run")
        out.append(record)
    return pd.DataFrame(out, columns=DIFFERENCE_COLUMNS)


def _paper_row_of(row: str) -> str:
    """``row.paper_row`` of ``conf/row/<row>.yaml`` ("" when the file has none)."""
    import yaml

    path = CONF_ROW / f"{row}.yaml"
    try:
        return str((yaml.safe_load(path.read_text()) or {}).get("row", {}).get("paper_row", ""))
    except (OSError, yaml.YAMLError):
        return ""


def _scene0_rows(results_dir: Path, detector: str, tracker: str, variant: str, name: str, block: str,
                 label: str | None = None) -> dict[str, dict]:
    """The ``+experiment=real_vs_sim`` runs of the paper row ``name``: scene 0 with real and with simulated lidar.

    They stand beside the ten-scene row (no paper value: the paper reports ten scenes), so a reader sees
    how far the simulated stand-in moves the row on the one scene where both exist. Their intervals resample
    blocks of frames of scene 0 (:mod:`framework.reports.uncertainty`).
    """
    from framework.reports.real_vs_sim import collect

    out = {}
    for (row, kind), (run_dir, m) in sorted(collect(results_dir).items(), key=lambda item: item[0][1] != "real"):
        if _paper_row_of(row) not in (name, label) or m.get("data", {}).get("embedded") is not True:
            continue
        text = f"{label or name} — scene 0, {kind} lidar"
        out[text] = _with_intervals(
            {"block": block, "paper_row": text, "paper_key": text, "row_kind": SCENE0, "paper_mota": float("nan"),
             "detector": detector,
             "tracker": tracker, "variant": variant, "data": _data_label(m),
             "run_dir": str(run_dir.relative_to(results_dir)) if run_dir.is_relative_to(results_dir)
             else str(run_dir), **{k: m.get(k) for k in ("mota", "motp", "hota", "id_switches",
                                                            "clear_id_switches", "n_gt")}}, m)
    return out


def _fmt(value: object, digits: int = 1, signed: bool = False) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, float):
        return f"{value:+.{digits}f}" if signed else f"{value:.{digits}f}"
    return str(value)


def _with_ci(value: object, low: object, high: object, signed: bool = False) -> str:
    """``86.7 [84.7, 88.9]``; the bare number when there is no interval."""
    text = _fmt(value, signed=signed)
    if text and not pd.isna(low) and not pd.isna(high):
        text += " " + (Interval(math.nan, float(low), float(high), "", 0).text() if not signed else
                       f"[{float(low):+.1f}, {float(high):+.1f}]")
    return text


THRESHOLDS = (
    "**Two thresholds.** *MOTA, paper protocol* is the paper's number: each run at the estimate-score threshold "
    "that maximises its MOTA **on these test scenes** (τ beside it) — a choice made where the result is measured, "
    "so it is optimistic, by more for a noisier curve. *MOTA, τ from scenes 10–20* is the same run at the "
    "threshold that maximised the *same row's* MOTA on the training scenes 10–20 (τ 10–20 beside it; the row's "
    "run with `dataset.scenes=train`), applied unchanged to scenes 0–9 by re-scoring the written estimates "
    "(`framework/tuning.py`): a held-out number, never above the paper-protocol one. Its interval is from the "
    "per-scene counts at that threshold. Rows named *cutoff c (tuned on 10–20)* apply one detection cutoff "
    "(detections of probability ≤ c dropped, in the detector), chosen on scenes 10–20 by `python run.py mode=tune "
    "tune.block=<block>` (`results/tune/<block>.md`), to every row of the block; *cutoff 0.15 (authors' note)* "
    "is the paper's w/o-genuity setting, applied to that row only.")

READING = (
    "How to read it: each row is a difference the paper claims, MOTA(first) − MOTA(second), with the paper's sign. "
    "*Ours* is the same difference between our two runs with its paired 95 % bootstrap interval: the ten scenes "
    f"are resampled with replacement {N_BOOT} times, the *same* scenes for both runs, and the difference is "
    "recomputed from the resampled counts (`framework/reports/uncertainty.py`). Pairing removes what the two "
    "runs share (how hard each scene is), so the interval is the uncertainty of the difference itself. "
    "**supported**: the interval lies entirely on the paper's side of 0. **contradicted**: it lies entirely on "
    "the other side — our runs show the opposite of the paper's claim. **not significant**: it contains 0; ten "
    "scenes cannot tell the sign (for a claim of *no* effect, `≈ 0`, that agrees with the paper, and the interval "
    "bounds how large an effect remains possible). Each difference is given twice: at the paper's protocol and "
    "with both runs at their thresholds from scenes 10–20 (held out). Rows ending *both at cutoff c* re-test the "
    "paper's claim between the two rows' tuned-cutoff versions (not the paper's rows; the paper Δ shown is that "
    "of its own rows). The HOTA difference (paper protocol) is shown for comparison, without a verdict "
    "(the paper reports no HOTA). An empty interval means a run is missing or predates per-scene counts.")


def _threshold_text(value: object) -> str:
    if value is None or pd.isna(value):
        return ""
    return "none kept" if math.isinf(float(value)) else f"{float(value):.3f}"


def _difference_name(d: dict) -> str:
    """``PointRCNN / PDFMHT − w/o Detectability``; a same-cutoff re-test names its cutoff once, at the end."""
    first, second = d.get("first_row") or d["first"], d.get("second_row") or d["second"]
    suffix = ""
    if not d.get("paper_claim", True) and ", cutoff " in first:
        first, _, cut = first.partition(", cutoff ")
        second, suffix = second.split(", cutoff ")[0], f", both at cutoff {cut}"
    if first.split(" / ")[0] == second.split(" / ")[0]:
        return f"{first} − {second.split(' / ', 1)[-1]}{suffix}"
    return f"{first} − {second}{suffix}"


def to_markdown(table: pd.DataFrame) -> str:
    """The table as the README and the notes show it, then the paper's claimed differences."""
    head = ["paper row", "paper MOTA", "MOTA, paper protocol [95 % CI]", "MOTP", "HOTA [95 % CI]", "τ",
            "MOTA, τ from scenes 10–20 [95 % CI]", "τ 10–20", "IDS (paper / CLEAR)", "n_gt", "data"]
    lines = ["# The paper's tracking table, reproduced", "",
             "Motro & Ghosh 2019, Table II (CLEAR MOTA at BEV IoU 0.3, scenes 0–9) beside PersistBench's runs. "
             "`data` says what each row's inputs are; `[stand-in]` rows do not use the paper's detector or sensor. "
             "Empty numbers: no finished run yet (`python run.py +experiment=paper_table`). "
             f"Brackets: 95 % bootstrap interval over the ten scenes (percentile, {N_BOOT} resamples, seed {SEED}); "
             f"the scene-0 rows resample blocks of {BLOCK_FRAMES} frames of that one scene instead, which only "
             "measures which stretches of scene 0 were scored and is optimistic. MOTP, HOTA and IDS are at the "
             "paper-protocol threshold.", "", THRESHOLDS, "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in table.itertuples(index=False):
        ids = "" if pd.isna(r.mota) else f"{_fmt(r.id_switches, 0)} / {_fmt(r.clear_id_switches, 0)}"
        lines.append("| " + " | ".join([
            r.paper_row, _fmt(r.paper_mota), _with_ci(r.mota, r.mota_low, r.mota_high), _fmt(r.motp),
            _with_ci(r.hota, r.hota_low, r.hota_high), "" if pd.isna(r.mota) else _threshold_text(r.threshold),
            _with_ci(r.heldout_mota, r.heldout_mota_low, r.heldout_mota_high), _threshold_text(r.heldout_threshold),
            ids, _fmt(r.n_gt, 0), "" if pd.isna(r.data) else str(r.data)]) + " |")
    differences = table.attrs.get("differences")
    if differences:
        lines += ["", "## The paper's claimed differences", "", READING, "",
                  "| difference | paper claims | paper Δ MOTA | our Δ MOTA, paper protocol [95 % CI] | verdict "
                  "| our Δ MOTA, τ from 10–20 [95 % CI] | verdict (τ from 10–20) | our Δ HOTA [95 % CI] "
                  "| the paper's words |", "|" + "---|" * 9]
        for d in differences:
            name = _difference_name(d)
            lines.append("| " + " | ".join([
                name, d["claim"], _fmt(d["paper_diff"], signed=True),
                _with_ci(d["mota_diff"], d["mota_low"], d["mota_high"], signed=True), f"**{d['verdict']}**",
                _with_ci(d.get("heldout_mota_diff"), d.get("heldout_mota_low"), d.get("heldout_mota_high"),
                         signed=True), f"**{d.get('heldout_verdict', '')}**",
                _with_ci(d["hota_diff"], d["hota_low"], d["hota_high"], signed=True), d["why"]]) + " |")
    return "\n".join(lines) + "\n"


def _tex(cell: str) -> str:
    return cell.replace("&", r"\&").replace("_", r"\_").replace("%", r"\%")


def to_latex(table: pd.DataFrame) -> str:
    """A tabular in the paper's layout, with our columns added, then one of the claimed differences."""
    out = [r"\begin{tabular}{|l|r|r|r|r|r|l|}",
           r"\hline Row & Paper MOTA & MOTA, paper protocol [95\% CI] & MOTA, $\tau$ from scenes 10--20 [95\% CI] "
           r"& MOTP & HOTA [95\% CI] & Data \\"]
    for r in table.itertuples(index=False):
        cells = [r.paper_row, _fmt(r.paper_mota), _with_ci(r.mota, r.mota_low, r.mota_high),
                 _with_ci(r.heldout_mota, r.heldout_mota_low, r.heldout_mota_high), _fmt(r.motp),
                 _with_ci(r.hota, r.hota_low, r.hota_high), "" if pd.isna(r.data) else str(r.data)]
        out.append(r"\hline " + " & ".join(_tex(c) for c in cells) + r" \\")
    out += [r"\hline", r"\end{tabular}"]
    differences = table.attrs.get("differences")
    if differences:
        out += ["", r"\begin{tabular}{|l|l|r|r|l|r|l|}",
                r"\hline Difference & Paper claims & Paper $\Delta$ & Our $\Delta$ MOTA [95\% CI] & Verdict "
                r"& Our $\Delta$, $\tau$ from 10--20 [95\% CI] & Verdict \\"]
        for d in differences:
            cells = [_difference_name(d), d["claim"],
                     _fmt(d["paper_diff"], signed=True),
                     _with_ci(d["mota_diff"], d["mota_low"], d["mota_high"], signed=True), d["verdict"],
                     _with_ci(d.get("heldout_mota_diff"), d.get("heldout_mota_low"), d.get("heldout_mota_high"),
                              signed=True), d.get("heldout_verdict", "")]
            out.append(r"\hline " + " & ".join(_tex(c) for c in cells) + r" \\")
        out += [r"\hline", r"\end{tabular}"]
    return "\n".join(out) + "\n"


def write_paper_table(results_dir: Path) -> pd.DataFrame:
    """Write ``paper_table.md``, ``.csv``, ``.tex``, ``paper_differences.csv`` and the per-block figures."""
    results_dir = Path(results_dir)
    table = build_paper_table(results_dir)
    differences = pd.DataFrame(table.attrs["differences"], columns=DIFFERENCE_COLUMNS)
    for name, frame in (("paper_table.csv", table), ("paper_differences.csv", differences)):
        buffer = io.StringIO()
        frame.to_csv(buffer, index=False)
        atomic_write_text(results_dir / name, buffer.getvalue())
    atomic_write_text(results_dir / "paper_table.md", to_markdown(table))
    atomic_write_text(results_dir / "paper_table.tex", to_latex(table))
    draw_figures(collect_runs(results_dir), results_dir)
    return table


def verdict_lines(table: pd.DataFrame, block: str) -> list[str]:
    """One line per claimed difference of ``block``: ours, its interval and the verdict, at both thresholds."""
    lines = []
    for d in table.attrs.get("differences", []):
        if d["block"] != block:
            continue
        ours = _with_ci(d["mota_diff"], d["mota_low"], d["mota_high"], signed=True) or "no run"
        held = _with_ci(d.get("heldout_mota_diff"), d.get("heldout_mota_low"), d.get("heldout_mota_high"),
                        signed=True) or "none"
        tag = "" if d.get("paper_claim", True) else " (not the paper's rows)"
        lines.append(f"{_difference_name(d)}{tag}: paper {_fmt(d['paper_diff'], signed=True)} (claims "
                     f"{d['claim']}), ours {ours}: {d['verdict']}; with τ from scenes 10–20 {held}: "
                     f"{d.get('heldout_verdict', '')}")
    return lines


def check_gaps(table: pd.DataFrame, block: str) -> list[str]:
    """One message per failure of ``block``: a contradicted claim, a claim without paired interval, a bad row.

    A *not significant* difference is no failure: ten scenes may be unable to tell its sign, and
    :func:`verdict_lines` reports it as such. Verdicts that decide are the paper's claims at the paper's
    protocol (:data:`CLAIMS`); the held-out and same-cutoff verdicts are reported, not enforced. Every row of
    the block must be scored on all :data:`PAPER_N_GT` objects and, once any row of the block has its threshold
    from scenes 10–20 (a run with ``dataset.scenes=train``; ``+experiment=paper_table`` runs both), every row
    must have it: a grid whose train runs half failed cannot pass. The tuned-cutoff rows are not the paper's:
    a results folder without any of them passes, but once one has a run every one must. The claims come from
    ``table.attrs["differences"]`` (:func:`build_paper_table`); a table without them fails every claim of the block.
    """
    differences = {(d["first"], d["second"]): d for d in table.attrs.get("differences", [])}
    failures = []
    for claim in (c for c in CLAIMS if c.block == block):
        d = differences.get((claim.first, claim.second))
        verdict = d["verdict"] if d else "no interval"
        if verdict == CONTRADICTED:
            failures.append(f"{claim.first} − {claim.second} = {d['mota_diff']:+.2f} "
                            f"[{d['mota_low']:+.2f}, {d['mota_high']:+.2f}] contradicts the paper's claim "
                            f"{CLAIM_TEXT[claim.sign]}: {claim.why}")
        elif verdict not in ("supported", "not significant"):
            failures.append(f"{claim.first} − {claim.second}: {verdict} (both runs must exist, on the same scenes, "
                            "with per-scene counts)")
    kind = table["row_kind"] if "row_kind" in table else pd.Series(PAPER, index=table.index)
    kind = kind.where(~table["paper_row"].str.contains(" — scene 0, ", regex=False), SCENE0)
    rows = table[(table["block"] == block) & (kind != SCENE0)]  # scene-0 rows score one scene by design
    cut = kind[rows.index] == CUTOFF
    if not rows.loc[cut, "mota"].notna().any():
        rows = rows[~cut]  # no tuned-cutoff row has run: none is required
    with_heldout = "heldout_mota" in rows and bool(rows["heldout_mota"].notna().any())
    for r in rows.itertuples(index=False):
        if pd.isna(r.mota) or int(r.n_gt) != PAPER_N_GT:
            failures.append(f"{r.paper_row}: n_gt {r.n_gt}, expected {PAPER_N_GT} (every row must be scored)")
        elif with_heldout and pd.isna(r.heldout_mota):
            failures.append(f"{r.paper_row}: no run on scenes 10-20 (dataset.scenes=train) of the same setting, so "
                            "no threshold chosen on them (python run.py +experiment=paper_table runs both)")
    return failures


def main(argv: list[str] | None = None) -> int:
    """``python -m framework.reports.paper_table RESULTS_DIR [--check BLOCK]``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results_dir", type=Path)
    parser.add_argument("--check", metavar="BLOCK",
                        help="exit 1 if a claimed difference of this block is contradicted or a row is missing")
    args = parser.parse_args(argv)
    table = write_paper_table(args.results_dir)
    print(to_markdown(table))
    if args.check:
        for line in verdict_lines(table, args.check):
            print(f"claim: {line}")
        failures = check_gaps(table, args.check)
        for failure in failures:
            print(f"REPRODUCTION FAILED: {failure}", file=sys.stderr)
        if failures:
            return 1
        print(f"reproduction of block {args.check!r}: no claimed difference contradicted, every row scored")
    return 0


if __name__ == "__main__":
    sys.exit(main())
