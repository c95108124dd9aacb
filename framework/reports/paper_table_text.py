"""How the paper table reads: markdown and LaTeX of :func:`framework.reports.paper_table.build_paper_table`.

Split from :mod:`framework.reports.paper_table` (issue 16): building the table (runs, thresholds,
intervals, verdicts) and printing it are two jobs. The reading notes (:data:`THRESHOLDS`, :data:`READING`)
are the text users see above the tables; the README points at them.
"""

from __future__ import annotations

import math

import pandas as pd

from framework.evaluation.units import BLOCK_FRAMES
from framework.reports.uncertainty import N_BOOT, SEED, Interval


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
    "(`framework/heldout.py`): a held-out number, never above the paper-protocol one. Its interval is from the "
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


