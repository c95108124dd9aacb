"""Per-scene results (``metrics.json["per_scene"]``): every scene's headline numbers at the run's threshold.

Why: a run's MOTA is one number over ten scenes; TrackEval and the KITTI devkit both print each
sequence's numbers, which is how a researcher finds the scene a tracker fails on. Each entry is computed
from the run's own matches at the run's own threshold (the one the global MOTA uses), so the counts add up:
``n_gt``, ``fp`` and ``fn`` (the paper's counts) sum to the run's ``n_gt``, ``fp``, ``fn``, and
``clear_id_switches`` to the run's CLEAR count; the ratios (MOTA, MOTP, HOTA, IDF1) are each scene's own.
A one-scene run's entry equals its global numbers.

Schema (one dict per scene, in run order; read by the report page, so kept exactly):
``sequence, first_frame, end_frame, n_gt`` (int), ``mota, motp, hota, idf1`` (float, percent),
``clear_id_switches, fp, fn`` (int).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from framework.evaluation.metrics.base import MetricInputs
from framework.evaluation.metrics.hota import combine_hota
from framework.evaluation.metrics.identity import identity_metrics
from framework.evaluation.units import frame_mota_counts, mota_from_counts

#: The keys of one ``per_scene`` entry, in order.
SCENE_KEYS = ("sequence", "first_frame", "end_frame", "n_gt", "mota", "motp", "hota", "idf1", "clear_id_switches",
              "fp", "fn")


def scene_results(inputs: MetricInputs, kept: float) -> list[dict[str, Any]]:
    """One :data:`SCENE_KEYS` dict per scene, at score threshold ``kept`` (the threshold the run's MOTA keeps).

    MOTA and MOTP are the paper's (the expression of :func:`~framework.evaluation.units.mota_from_counts`,
    MOTP the mean BEV IoU of the kept true positives); HOTA, IDF1 and the CLEAR ID switches are computed on
    the same estimates as the run's (``inputs.standard``).
    """
    out = []
    for i, scene in enumerate(inputs.scenes):
        counts = {k: int(v.sum()) for k, v in frame_mota_counts(inputs.matches[i], inputs.records[i], kept).items()}
        rec = inputs.records[i]
        kept_tp = (rec.score >= kept) & rec.tp
        motp = 100.0 * float(rec.iou[kept_tp].sum()) / counts["tp"] if counts["tp"] > 0 else 0.0
        mota = float(mota_from_counts(counts["n_gt"], counts["tp"], counts["fp"], counts["ids"]))
        out.append({
            "sequence": int(scene.sequence), "first_frame": int(scene.first_frame), "end_frame": int(scene.end_frame),
            "n_gt": counts["n_gt"], "mota": mota, "motp": motp,
            "hota": 100.0 * float(combine_hota([inputs.hota_parts[i]])["HOTA"]),
            "idf1": 100.0 * float(identity_metrics(inputs.standard[i], inputs.params.iou_threshold)["IDF1"]),
            "clear_id_switches": int(inputs.clear_parts[i]["IDSW"]), "fp": counts["fp"], "fn": counts["fn"],
        })
    return out


def scene_totals(metrics: dict[str, Any]) -> dict[str, Any]:
    """The total row of the per-scene table: the run's own numbers (sums for the counts, global ratios)."""
    rows = metrics.get("per_scene") or []
    return {"sequence": "all", "first_frame": "", "end_frame": "",
            "n_gt": metrics.get("n_gt", sum(r["n_gt"] for r in rows)),
            **{k: metrics.get(k, float("nan")) for k in ("mota", "motp", "hota", "idf1")},
            "clear_id_switches": metrics.get("clear_id_switches", sum(r["clear_id_switches"] for r in rows)),
            "fp": metrics.get("fp", sum(r["fp"] for r in rows)), "fn": metrics.get("fn", sum(r["fn"] for r in rows))}


def per_scene_rows(metrics: dict[str, Any]) -> list[dict[str, Any]]:
    """The per-scene entries of a run's metrics (empty for a run written before they existed)."""
    rows = metrics.get("per_scene")
    return list(rows) if isinstance(rows, list) else []


def _cell(value: Any, key: str) -> str:
    if isinstance(value, float):
        return "nan" if not np.isfinite(value) else f"{value:.1f}"
    return str(value)


def per_scene_markdown(metrics: dict[str, Any]) -> str:
    """A markdown table of the scenes and a total row (``per_scene.md``)."""
    head = ("scene", "frames", "n_gt", "MOTA", "MOTP", "HOTA", "IDF1", "CLEAR IDS", "FP", "FN")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    rows = per_scene_rows(metrics)
    for r in [*rows, scene_totals(metrics)] if rows else []:
        frames = f"{r['first_frame']}–{r['end_frame']}" if r["first_frame"] != "" else ""
        scene = f"{r['sequence']:04d}" if isinstance(r["sequence"], int) else "**all**"
        cells = [scene, frames, *(_cell(r[k], k) for k in SCENE_KEYS[3:])]
        lines.append("| " + " | ".join(cells) + " |")
    note = ("\nAt the run's score threshold ({:.4g}); MOTA and MOTP as the paper counts them, HOTA, IDF1 and "
            "CLEAR ID switches on the same estimates. The last row is the run's own result (counts: sums)."
            .format(float(metrics.get("threshold", float("nan")))))
    return "\n".join(lines) + "\n" + note + "\n"


def per_scene_console(metrics: dict[str, Any]) -> str:
    """The compact per-scene table printed at the end of a run (fixed-width columns, one line a scene)."""
    rows = per_scene_rows(metrics)
    if not rows:
        return ""
    head = f"{'scene':>5} {'n_gt':>6} {'MOTA':>6} {'MOTP':>6} {'HOTA':>6} {'IDF1':>6} {'IDS':>5} {'FP':>6} {'FN':>6}"
    lines = [head]
    for r in [*rows, scene_totals(metrics)]:
        scene = f"{r['sequence']:04d}" if isinstance(r["sequence"], int) else "all"
        lines.append(f"{scene:>5} {r['n_gt']:>6} {r['mota']:>6.1f} {r['motp']:>6.1f} {r['hota']:>6.1f} "
                     f"{r['idf1']:>6.1f} {r['clear_id_switches']:>5} {r['fp']:>6} {r['fn']:>6}")
    return "\n".join(lines)


__all__ = ["SCENE_KEYS", "per_scene_console", "per_scene_markdown", "per_scene_rows", "scene_results",
           "scene_totals"]
