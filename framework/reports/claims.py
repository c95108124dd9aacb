"""The paper's claimed differences and our paired test of each (the second table of ``paper_table.md``).

Split from :mod:`framework.reports.paper_table` (issue 16): the table of rows is built there; this module
holds what the paper *claims* between rows (:data:`CLAIMS`, each with the paper's sentence) and
:func:`build_differences`, which turns two runs' per-unit counts into our paired difference, its 95 %
bootstrap interval (:func:`framework.reports.uncertainty.paired_difference`) and a verdict.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pandas as pd

from framework.reports.uncertainty import paired_difference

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


