"""The paper's tracking table beside ours: ``results/paper_table.{md,csv,tex}`` and the CI gap check.

One row per row of the paper's Table II (``paper_values.csv``), in the paper's order, filled from the
finished runs on the paper's scenes (``metrics.json`` under ``results/``): paper MOTA, our MOTA,
MOTP, HOTA, ID switches (the paper's and CLEAR's) and a data column that says what the inputs were,
so a stand-in can never be read as the real detector. Rows without a run stay, with empty numbers.

``python -m framework.reports.paper_table results --check pointrcnn`` exits 1 when a reproduced gap
of that block leaves its tolerance (:data:`GAP_CHECKS`); CI runs it after the PointRCNN block.
"""

from __future__ import annotations

import argparse
import io
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from framework.io import atomic_write_text
from framework.reports.tables import build_table, collect_runs, draw_figures, paper_values

#: Short data labels per detector; stand-ins are appended from each run's own provenance.
DATA_LABELS = {"pointrcnn": "real PointRCNN", "voxeljones": "VoxelJones BT630", "mono3d": "mono3d from RRC 2D",
               "monogrnet": "real MonoGRNet", "fusion": "mono3d from RRC 2D + 6-laser lidar"}
COLUMNS = ["block", "paper_row", "paper_mota", "mota", "motp", "hota", "id_switches", "clear_id_switches", "n_gt",
           "data", "detector", "tracker", "variant", "run_dir"]


@dataclass(frozen=True)
class GapCheck:
    """``first − second`` (MOTA) must satisfy ``low ≤ gap ≤ high``; ``why`` justifies the band."""

    block: str
    first: str
    second: str
    low: float
    high: float
    why: str


GAP_CHECKS = (
    GapCheck("pointrcnn", "PointRCNN / PDFMHT", "PointRCNN / AB3DMOT", 2.0, math.inf,
             "paper +4.1; our detections are AB3DMOT's PointRCNN, not the paper's, so the gap is smaller (+2.7) "
             "but must stay clearly positive"),
    GapCheck("pointrcnn", "PointRCNN / PDFMHT", "PointRCNN / w/o Genuity", 2.0, math.inf,
             "paper +5.2: modelling persistent false positives is the paper's main gain"),
    GapCheck("pointrcnn", "PointRCNN / PDFMHT", "PointRCNN / w/o Detectability", -1.5, 1.5,
             "paper +0.2: with a strong detector, persistent misses change little either way"),
)
#: Scored ground-truth objects of the paper's scenes (our evaluation of SPEC §2): every row must see them all.
PAPER_N_GT = 8307


def _data_label(metrics: dict) -> str:
    label = DATA_LABELS.get(metrics["detector"], metrics["detector"])
    stand_ins = metrics.get("data", {}).get("stand_ins", [])
    if "lidar" in stand_ins:
        label += ", simulated lidar"
    return label + (" [stand-in]" if stand_ins else "")


def build_paper_table(results_dir: Path) -> pd.DataFrame:
    """The paper's rows, each with the latest finished run of its (detector, tracker, variant) on the paper scenes."""
    results_dir = Path(results_dir)
    runs = collect_runs(results_dir)
    metrics_of = {str(p.relative_to(results_dir)) if p.is_relative_to(results_dir) else str(p): m for p, m in runs}
    ours = build_table(runs, results_dir)
    # Only runs on the paper's scenes whose inputs are the unmodified embedded data stand beside the paper.
    ours = ours[(ours["scenes"] == "paper") & ours["embedded"].astype(bool)]
    rows: dict[str, dict] = {}
    for paper in paper_values().itertuples(index=False):
        key = (paper.detector, paper.tracker, paper.variant)
        found = ours[(ours["detector"] == key[0]) & (ours["tracker"] == key[1]) & (ours["variant"] == key[2])]
        name = paper.paper_row.split(" (ours")[0]  # the mono3d stand-in fills the MonoGRNet row
        if name in rows and not pd.isna(rows[name]["mota"]):
            continue
        row = {"block": paper.detector if paper.detector not in ("mono3d", "monogrnet", "fusion") else "monogrnet",
               "paper_row": name, "paper_mota": paper.paper_mota, "detector": key[0], "tracker": key[1],
               "variant": key[2], "mota": float("nan")}
        if len(found):
            run = found.iloc[-1]
            m = metrics_of.get(run["run_dir"], {})
            row.update({k: run[k] for k in ("mota", "motp", "hota", "id_switches", "clear_id_switches", "n_gt",
                                            "run_dir")})
            row["data"] = _data_label(m) if m else run["data"]
        rows[name] = row
    return pd.DataFrame(list(rows.values()), columns=COLUMNS)


def _fmt(value: object, digits: int = 1) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    return f"{value:.{digits}f}" if isinstance(value, float) else str(value)


def to_markdown(table: pd.DataFrame) -> str:
    """The table as the README and the notes show it."""
    head = ["paper row", "paper MOTA", "MOTA", "MOTP", "HOTA", "IDS (paper / CLEAR)", "n_gt", "data"]
    lines = ["# The paper's tracking table, reproduced", "",
             "Motro & Ghosh 2019, Table II (CLEAR MOTA at BEV IoU 0.3, scenes 0–9) beside PersistBench's runs. "
             "`data` says what each row's inputs are; `[stand-in]` rows do not use the paper's detector or sensor. "
             "Empty numbers: no finished run yet (`python run.py +experiment=paper_table`).", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in table.itertuples(index=False):
        ids = "" if pd.isna(r.mota) else f"{_fmt(r.id_switches, 0)} / {_fmt(r.clear_id_switches, 0)}"
        lines.append("| " + " | ".join([r.paper_row, _fmt(r.paper_mota), _fmt(r.mota), _fmt(r.motp), _fmt(r.hota), ids,
                                        _fmt(r.n_gt, 0), "" if pd.isna(r.data) else str(r.data)]) + " |")
    return "\n".join(lines) + "\n"


def to_latex(table: pd.DataFrame) -> str:
    """A tabular in the paper's layout, with our columns added."""
    out = [r"\begin{tabular}{|l|r|r|r|r|l|}", r"\hline Row & Paper MOTA & MOTA & MOTP & HOTA & Data \\"]
    for r in table.itertuples(index=False):
        cells = [r.paper_row, _fmt(r.paper_mota), _fmt(r.mota), _fmt(r.motp), _fmt(r.hota),
                 "" if pd.isna(r.data) else str(r.data)]
        out.append(r"\hline " + " & ".join(c.replace("&", r"\&").replace("_", r"\_") for c in cells) + r" \\")
    out += [r"\hline", r"\end{tabular}"]
    return "\n".join(out) + "\n"


def write_paper_table(results_dir: Path) -> pd.DataFrame:
    """Write ``paper_table.md``, ``.csv``, ``.tex`` and the per-block four-panel figures into ``results_dir``."""
    results_dir = Path(results_dir)
    table = build_paper_table(results_dir)
    buffer = io.StringIO()
    table.to_csv(buffer, index=False)
    atomic_write_text(results_dir / "paper_table.csv", buffer.getvalue())
    atomic_write_text(results_dir / "paper_table.md", to_markdown(table))
    atomic_write_text(results_dir / "paper_table.tex", to_latex(table))
    draw_figures(collect_runs(results_dir), results_dir)
    return table


def check_gaps(table: pd.DataFrame, block: str) -> list[str]:
    """One message per failed check of ``block`` (a missing row is a failure too)."""
    mota = dict(zip(table["paper_row"], table["mota"], strict=True))
    failures = []
    for check in (c for c in GAP_CHECKS if c.block == block):
        a, b = mota.get(check.first, float("nan")), mota.get(check.second, float("nan"))
        gap = a - b
        if math.isnan(gap) or not check.low <= gap <= check.high:
            failures.append(f"{check.first} − {check.second} = {gap:+.2f}, expected in [{check.low}, {check.high}] "
                            f"({check.why})")
    for r in table[table["block"] == block].itertuples(index=False):
        if pd.isna(r.mota) or int(r.n_gt) != PAPER_N_GT:
            failures.append(f"{r.paper_row}: n_gt {r.n_gt}, expected {PAPER_N_GT} (every row must be scored)")
    return failures


def main(argv: list[str] | None = None) -> int:
    """``python -m framework.reports.paper_table RESULTS_DIR [--check BLOCK]``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results_dir", type=Path)
    parser.add_argument("--check", metavar="BLOCK", help="exit 1 if a gap of this block leaves its tolerance")
    args = parser.parse_args(argv)
    table = write_paper_table(args.results_dir)
    print(to_markdown(table))
    if args.check:
        failures = check_gaps(table, args.check)
        for failure in failures:
            print(f"REPRODUCTION FAILED: {failure}", file=sys.stderr)
        if failures:
            return 1
        print(f"reproduction of block {args.check!r}: every gap within its tolerance")
    return 0


if __name__ == "__main__":
    sys.exit(main())
