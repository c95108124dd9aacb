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
applied unchanged to the test run's written estimates (:mod:`framework.heldout`). The second MOTA, its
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
from pathlib import Path

import numpy as np
import pandas as pd

from framework import heldout
from framework.errors import PersistBenchError
from framework.io import atomic_write_text
from framework.reports.claims import CLAIM_TEXT, CLAIMS, DIFFERENCE_COLUMNS, Claim, build_differences
from framework.reports.paper_table_text import to_latex, to_markdown, verdict_lines
from framework.reports.tables import (
    OLDER_CODE,
    build_table,
    collect_runs,
    draw_figures,
    is_current_code,
    lidar_label,
    paper_values,
)
from framework.reports.uncertainty import CONTRADICTED, interval
from framework.rows import CONF_ROW, RowConfig, row_configs, row_variant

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

    The threshold comes from the train run alone (:func:`framework.heldout.heldout_threshold`). The test run is
    re-scored at it (:func:`framework.heldout.heldout_metrics`, cached in ``<results>/heldout/``); without its
    estimates, or with ``rescore=False``, the MOTA is read from its ``curves.csv`` and has no interval.
    """
    found = heldout.train_run_of(m, runs)
    if found is None:
        return None
    train_dir, train = found
    threshold = heldout.heldout_threshold(train)
    row.update({"heldout_threshold": threshold, "train_mota": float(train.get("mota", math.nan)),
                "train_run_dir": _relative(train_dir, results_dir)})
    metrics = None
    if rescore:
        try:
            metrics = heldout.heldout_metrics(run_dir, threshold, results_dir / "heldout")
        except (PersistBenchError, OSError, KeyError, TypeError, ValueError):
            metrics = None  # no estimates to re-score: the curves still give the number
    if metrics is None:
        with contextlib.suppress(OSError, KeyError, ValueError, pd.errors.ParserError):  # no curves: no number
            row["heldout_mota"] = heldout.mota_at_threshold(pd.read_csv(run_dir / "curves.csv"), threshold)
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


def prime_heldout(run_dir: Path, results_dir: Path) -> int:
    """Re-score now the held-out pairs that the finished run ``run_dir`` completes; the number re-scored.

    Called by each job of ``+experiment=paper_table`` as it ends (:mod:`framework.experiments`), in the
    launcher's parallel workers, so that the table written at the grid's serial end finds every re-scoring
    in the cache (:func:`framework.heldout.heldout_metrics`, keyed by the test run's ``metrics.json`` bytes
    and the threshold: an entry that no longer matches is simply recomputed then).
    """
    runs = collect_runs(Path(results_dir))
    pairs = heldout.pairs_with(run_dir, runs)
    for test_dir, threshold in pairs:
        heldout.heldout_metrics(test_dir, threshold, Path(results_dir) / "heldout")
    return len(pairs)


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
