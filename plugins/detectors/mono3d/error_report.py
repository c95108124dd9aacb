"""Held-out error tables of the camera stand-in: range and heading error by distance band (issue 15).

Split from :mod:`.calibrate` (issue 16: one job per module): ``calibrate`` *fits* the camera model on
scenes 10–20; this module only *measures* it — :func:`range_error_table` (along-track range error of
matched RRC boxes per label-range bin, per range method) and :func:`error_report` (range and heading
error per distance band on the held-out scenes 0–9), with their markdown forms.
``python -m plugins.detectors.mono3d.calibrate --report`` writes the report.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from framework.kitti.calib import read_calibration
from framework.kitti.layout import KittiTrackingRoot, default_root
from plugins.detectors.mono3d.calibration_data import collect
from plugins.detectors.mono3d.geometry import along_across
from plugins.detectors.mono3d.heading import wrap_half

FloatArray = NDArray[np.float64]

#: Label-range bins [m] of :func:`range_error_table`.
TABLE_BINS: tuple[float, ...] = (0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 80.0)


def robust_sd(v: FloatArray) -> float:
    """1.4826 × median absolute deviation: the std of the Gaussian core, blind to the outlier tail."""
    return 1.4826 * float(np.median(np.abs(v - np.median(v)))) if len(v) else math.nan


def range_error_table(sequences: Sequence[int], params: object | None = None, root: str | Path | None = None,
                      bins: Sequence[float] = TABLE_BINS, methods: Sequence[str] = ("ground", "fused")
                      ) -> dict[str, object]:
    """Along-track error (label − detector, along the line of sight) of matched RRC boxes by label-range bin.

    A check, not a fit, so it may run on the evaluated scenes 0–9. The detector's own
    :func:`~plugins.detectors.mono3d.detector.measure` (flat ground) runs on every matched box not
    cut at the image bottom, once per ``range_method`` in ``methods``; the rows compared are those
    every method measures. Returns ``rows`` (one dict per bin: ``lo``, ``hi``, ``n`` and per method
    ``<m>_median``, ``<m>_sd`` (robust), ``<m>_model_sd`` (median reported std), ``<m>_within_2m``),
    ``extra`` (boxes only the fused detector measures: bottom edge above the horizon) and
    ``disagree`` (fused rows decided by the gate, and the fraction in which the height range was
    the closer one).
    """
    import dataclasses

    from plugins.detectors.mono3d.detector import Mono3DParams, measure
    from plugins.detectors.mono3d.geometry import SOURCE_DISAGREE

    base = params if params is not None else Mono3DParams()
    tree = KittiTrackingRoot(root or default_root())
    data = collect(root, sequences)
    errors: dict[str, list[FloatArray]] = {m: [] for m in methods}
    stds: dict[str, list[FloatArray]] = {m: [] for m in methods}
    valid: dict[str, list[NDArray]] = {m: [] for m in methods}
    label_range, gate_rows = [], []
    for sequence in np.unique(data.sequence):
        rows = np.flatnonzero((data.sequence == sequence) & data.positive & ~data.bottom_cut)
        if not len(rows):
            continue
        calibration = read_calibration(tree.calib_path(int(sequence)))
        label = data.label_xy[rows]
        label_range.append(np.hypot(label[:, 0], label[:, 1]))
        for method in methods:
            m = measure(data.bbox2d[rows], calibration, dataclasses.replace(base, ground="flat", range_method=method))
            with np.errstate(invalid="ignore"):
                along, _ = along_across(label, m.xy)
            errors[method].append(along)
            stds[method].append(m.range_std)
            valid[method].append(m.valid)
            if method == "fused":
                sel = m.source == SOURCE_DISAGREE
                closer = np.abs(label_range[-1] - m.height_range) < np.abs(label_range[-1] - m.ground_range)
                gate_rows.append(closer[sel])
    r = np.concatenate(label_range)
    err = {m: np.concatenate(v) for m, v in errors.items()}
    sd = {m: np.concatenate(v) for m, v in stds.items()}
    ok = {m: np.concatenate(v) for m, v in valid.items()}
    common = np.logical_and.reduce([ok[m] for m in methods])
    out_rows = []
    for lo, hi in itertools.pairwise(bins):
        sel = common & (r >= lo) & (r < hi)
        row: dict[str, float] = {"lo": lo, "hi": hi, "n": int(sel.sum())}
        for m in methods:
            e = err[m][sel]
            row[f"{m}_median"] = float(np.median(e)) if len(e) else math.nan
            row[f"{m}_sd"] = robust_sd(e)
            row[f"{m}_model_sd"] = float(np.median(sd[m][sel])) if len(e) else math.nan
            row[f"{m}_within_2m"] = float(np.mean(np.abs(e) < 2.0)) if len(e) else math.nan
        out_rows.append(row)
    closer = np.concatenate(gate_rows) if gate_rows else np.zeros(0, bool)
    return {"rows": out_rows, "n_rows": int(common.sum()),
            "extra": int(np.sum(np.logical_or.reduce([ok[m] for m in methods]) & ~common)),
            "disagree": (int(len(closer)), float(closer.mean()) if len(closer) else math.nan)}


def format_range_table(table: dict[str, object], methods: Sequence[str] = ("ground", "fused")) -> str:
    """:func:`range_error_table` as a Markdown table."""
    head = "| label range [m] | n | " + " | ".join(
        f"{m} median [m] | {m} robust sd [m] | {m} model sd [m] | {m} within 2 m" for m in methods) + " |"
    lines = [head, "|---|---|" + "---|" * (4 * len(methods))]
    for row in table["rows"]:  # type: ignore[union-attr]
        cells = " | ".join(f"{row[f'{m}_median']:+.2f} | {row[f'{m}_sd']:.2f} | {row[f'{m}_model_sd']:.2f} | "
                           f"{row[f'{m}_within_2m']:.2f}" for m in methods)
        lines.append(f"| {row['lo']:.0f}-{row['hi']:.0f} | {row['n']} | {cells} |")
    n_gate, closer = table["disagree"]  # type: ignore[misc]
    lines.append(f"\n{table['n_rows']} boxes measured by every method; {table['extra']} more only by some "
                 f"(bottom edge above the horizon); fused: {n_gate} decided by the gate, height range closer in "
                 f"{closer:.0%} of them")
    return "\n".join(lines)


#: Label-range bands [m] of :func:`error_report`.
REPORT_BANDS: tuple[float, ...] = (0.0, 10.0, 20.0, 30.0, 40.0, 60.0, math.inf)
#: A label heading farther than this from the ego lane's axis (modulo π) counts as "not along the lane" [rad].
ALIGNED = 0.3
#: Where ``--report`` writes :func:`format_error_report` (relative to the working directory).
REPORT_PATH = Path("results") / "mono3d" / "errors.md"


def error_report(sequences: Sequence[int] = range(10), params: object | None = None,
                 root: str | Path | None = None) -> dict[str, object]:
    """Range and heading error of the detector's matched boxes by label-range band: an evaluation, never a fit.

    Every RRC box of ``sequences`` matched to a labelled Car/Van (image IoU ≥ 0.5) that the
    detector measures (flat ground, as the camera-only rows; boxes cut by the image border
    included) is compared with its label: range error = detector range − label range [m]; heading
    error = detector heading − label heading modulo π, in [−π/2, π/2) [rad] (flip-aware: the
    tracker and the BEV IoU ignore front/back), for ``heading_method=aspect`` ("new") and
    ``constant`` (heading 0, "old"). Returns ``rows`` (one dict per band of :data:`REPORT_BANDS`
    and one ``all``), ``off_lane`` (the same for cars heading more than :data:`ALIGNED` from the
    lane's axis) and ``n``.
    """
    import dataclasses

    from plugins.detectors.mono3d.detector import Mono3DParams, heading, measure

    base = dataclasses.replace(params if params is not None else Mono3DParams(), ground="flat", oracle="none")
    flat = {"new": dataclasses.replace(base, heading_method="aspect"),
            "old": dataclasses.replace(base, heading_method="constant")}
    tree = KittiTrackingRoot(root or default_root())
    data = collect(root, sequences)
    cols: dict[str, list[FloatArray]] = {k: [] for k in ("range", "label", "new", "old", "truth", "cut")}
    for sequence in np.unique(data.sequence):
        rows = np.flatnonzero((data.sequence == sequence) & data.positive)
        calibration = read_calibration(tree.calib_path(int(sequence)))
        m = measure(data.bbox2d[rows], calibration, flat["new"])
        ok = m.valid
        label = data.label_xy[rows][ok]
        cols["range"].append(m.range[ok])
        cols["label"].append(np.hypot(label[:, 0], label[:, 1]))
        cols["truth"].append(data.label_heading[rows][ok])
        cols["cut"].append((m.cut.bottom | m.cut.side | m.cut.top)[ok])
        for name, p in flat.items():
            cols[name].append(heading(data.bbox2d[rows], m, p).heading[ok])
    c = {k: np.concatenate(v) for k, v in cols.items()}
    range_error = c["range"] - c["label"]
    errors = {name: wrap_half(c[name] - c["truth"]) for name in flat}
    off_lane = np.abs(wrap_half(c["truth"])) > ALIGNED

    def band_rows(subset: NDArray[np.bool_]) -> list[dict[str, float]]:
        out = []
        bands = [*itertools.pairwise(REPORT_BANDS), (REPORT_BANDS[0], REPORT_BANDS[-1])]
        for k, (lo, hi) in enumerate(bands):
            sel = subset & (c["label"] >= lo) & (c["label"] < hi)
            row: dict[str, float] = {"lo": lo, "hi": hi, "all": k == len(bands) - 1, "n": int(sel.sum()),
                                     "cut": int(c["cut"][sel].sum())}
            e = range_error[sel]
            row.update(range_median=float(np.median(e)) if len(e) else math.nan, range_sd=robust_sd(e),
                       range_within_2m=float(np.mean(np.abs(e) < 2.0)) if len(e) else math.nan)
            for name, err in errors.items():
                h = err[sel]
                row.update({f"{name}_median": float(np.median(h)) if len(h) else math.nan,
                            f"{name}_sd": robust_sd(h),
                            f"{name}_abs_median": float(np.median(np.abs(h))) if len(h) else math.nan,
                            f"{name}_abs_mean": float(np.mean(np.abs(h))) if len(h) else math.nan,
                            f"{name}_within_0.2": float(np.mean(np.abs(h) < 0.2)) if len(h) else math.nan})
            out.append(row)
        return out

    everything = np.ones(len(range_error), bool)
    return {"rows": band_rows(everything), "off_lane": band_rows(off_lane), "n": int(len(range_error)),
            "sequences": [int(s) for s in np.unique(data.sequence)]}


def format_error_report(report: dict[str, object]) -> str:
    """:func:`error_report` as Markdown (``results/mono3d/errors.md``)."""
    seqs = report["sequences"]  # type: ignore[index]
    lines = [f"# mono3d: range and heading error on scenes {seqs[0]}-{seqs[-1]} (held out: evaluation only)", "",
             f"Written by `python -m plugins.detectors.mono3d.calibrate --report`. {report['n']} RRC boxes "
             "matched to labelled Car/Van (image IoU >= 0.5) that the detector measures (flat ground, as in the "
             "camera-only rows), boxes cut by the image border included (column `cut`); bands by label range. "
             "Every constant was fitted on scenes 10-20. Range error = detector - label [m]. Heading error = "
             "detector - label modulo pi, in [-pi/2, pi/2) [rad] (flip-aware: front/back is not observable in a "
             "2-D box, and neither the tracker nor the BEV IoU needs it); *new* = `heading_method=aspect` "
             "(aspect ratio + bearing), *old* = `constant` (always 0). Robust sd = 1.4826 MAD.", ""]

    def table(rows: list[dict[str, float]]) -> list[str]:
        out = ["| label range [m] | n | cut | range median [m] | range robust sd [m] | range within 2 m "
               "| heading median new / old [rad] | heading robust sd new / old [rad] "
               "| median abs heading error new / old [rad] | mean abs new / old [rad] | within 0.2 rad new / old |",
               "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            name = "all" if r["all"] else (f"{r['lo']:.0f}+" if math.isinf(r["hi"]) else f"{r['lo']:.0f}-{r['hi']:.0f}")
            out.append(f"| {name} | {r['n']} | {r['cut']} | {r['range_median']:+.2f} | {r['range_sd']:.2f} | "
                       f"{r['range_within_2m']:.2f} | {r['new_median']:+.3f} / {r['old_median']:+.3f} | "
                       f"{r['new_sd']:.3f} / {r['old_sd']:.3f} | "
                       f"{r['new_abs_median']:.3f} / {r['old_abs_median']:.3f} | "
                       f"{r['new_abs_mean']:.3f} / {r['old_abs_mean']:.3f} | "
                       f"{r['new_within_0.2']:.2f} / {r['old_within_0.2']:.2f} |")
        return out

    lines += ["## All matched boxes", "", *table(report["rows"]), "",  # type: ignore[arg-type]
              f"## Cars not along the ego lane (label heading more than {ALIGNED} rad from 0 and pi)", "",
              *table(report["off_lane"]), ""]  # type: ignore[arg-type]
    return "\n".join(lines)


