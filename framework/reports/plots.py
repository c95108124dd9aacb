"""The paper's four-panel figure (Figs. 4–6), with recall on every x axis.

Panels: precision at BEV IoU 0.3; close-fit recall (IoU 0.7); cumulative CLEAR ID switches (the paper's text
defines this panel by the CLEAR MOT metrics; the paper-convention count stays in ``metrics.json`` and
``curves.csv``); precision of the 1-second-ahead predictions at IoU 0.1. Each tracker variant is one line
on every panel, and each curve's best-MOTA operating point is marked, so the table's number can be found
on the plot.

Why these styles: variants of one tracker often overlap, so each gets a colour of the Okabe–Ito palette
(told apart with the common colour-vision deficiencies), its own dash pattern, and earlier lines are drawn
wider, so a line lying exactly on another still shows at its edges.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from framework.io import atomic_save

PANELS = (
    ("precision", "precision (BEV IoU 0.3)"),
    ("close_fit_recall", "close-fit recall (IoU 0.7)"),
    ("clear_id_switches", "CLEAR ID switches"),
    ("prediction", "1 s prediction precision (IoU 0.1)"),
)
#: Okabe & Ito (2008) colour-blind-safe palette, yellow last (faint on white).
PALETTE = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#F0E442")
LINESTYLES = ("-", "--", "-.", ":", (0, (5, 1, 1, 1, 1, 1)), (0, (1, 3)))
CAPTION = ("Dots: each variant's best-MOTA operating point (the score threshold its table row reports; MOTA in the "
           "legend). Panel 3: CLEAR ID switches (last-matched) at the thresholds of the sweep; curves without that "
           "column (older runs) show the paper's previous-frame count.")


def style(index: int) -> dict:
    """Colour, dash pattern and width of the ``index``-th line (earlier lines wider, so none hides)."""
    return {"color": PALETTE[index % len(PALETTE)], "linestyle": LINESTYLES[index % len(LINESTYLES)],
            "lw": max(1.2, 2.8 - 0.4 * index)}


def _switches(cur: pd.DataFrame) -> pd.DataFrame:
    """(recall, switches) of panel 3: the CLEAR column's points where it exists, else the paper count."""
    if "clear_id_switches" in cur and cur["clear_id_switches"].notna().any():
        rows = cur[cur["clear_id_switches"].notna()]
        return pd.DataFrame({"recall": rows["recall"], "clear_id_switches": rows["clear_id_switches"]})
    return pd.DataFrame({"recall": cur.get("recall", []), "clear_id_switches": cur.get("id_switches", [])})


def legend_label(label: str, cur: pd.DataFrame) -> str:
    """``label`` with the MOTA of its marked operating point."""
    if "mota" in cur and len(cur):
        return f"{label} — MOTA {100.0 * float(cur['mota'].max()):.1f}"
    return label


def _switch_axis(ax: plt.Axes, tops: dict[str, float]) -> None:
    """Panel 3's linear axis from 0 with integer ticks.

    A no-tracking baseline has thousands of switches and trackers tens: on one linear axis the trackers would
    lie flat on 0, so a curve more than ten times above the median of the curves (and above 100) is left off
    scale and named (with its highest count) in the panel.
    """
    values = sorted(tops.values())
    median = values[(len(values) - 1) // 2] if values else 0.0
    off = {k: v for k, v in tops.items() if len(values) > 1 and v > 10 * max(median, 10.0)}
    shown = [v for k, v in tops.items() if k not in off]
    ax.set_ylim(0, max(5.0, 1.1 * max(shown, default=0.0)))
    ax.yaxis.set_major_locator(MaxNLocator(integer=True, nbins=6))
    if off:
        text = "off scale: " + "; ".join(f"{k} (up to {v:.0f})" for k, v in off.items())
        ax.text(0.02, 0.97, "\n".join(textwrap.wrap(text, 45)), transform=ax.transAxes, ha="left", va="top",
                fontsize=8, color="0.3")


def four_panel(curves: dict[str, tuple[pd.DataFrame, pd.DataFrame | None]], path: Path, title: str = "",
               notes: str = "") -> None:
    """Draw one four-panel figure into ``path``; ``curves`` maps a legend name to (curves, prediction curves)."""
    fig = draw_four_panel(curves, title, notes)
    # zlib level 1: a larger file than the default 6, written several times faster (the PNG is every run's)
    atomic_save(path, lambda tmp: fig.savefig(tmp, dpi=110, pil_kwargs={"compress_level": 1}))
    plt.close(fig)


def draw_four_panel(curves: dict[str, tuple[pd.DataFrame, pd.DataFrame | None]], title: str = "",
                    notes: str = "") -> Figure:
    """The figure of :func:`four_panel`, not saved (the caller closes it)."""
    fig, axes = plt.subplots(1, 4, figsize=(18, 4.9), constrained_layout=True)
    top_switches: dict[str, float] = {}
    no_predictions: list[str] = []
    for index, (label, (cur, pred)) in enumerate(curves.items()):
        kw = style(index)
        best = cur["mota"].idxmax() if "mota" in cur and len(cur) else None
        for ax, (key, _) in zip(axes, PANELS, strict=True):
            frame = pred if key == "prediction" else _switches(cur) if key == "clear_id_switches" else cur
            y_key = "precision" if key == "prediction" else key
            if frame is None or len(frame) == 0:
                if key == "prediction":
                    no_predictions.append(label)
                continue
            ax.plot(frame["recall"], frame[y_key], label=legend_label(label, cur), zorder=2 + index, **kw)
            if key == "clear_id_switches":
                top_switches[label] = float(frame[y_key].max())
            if key != "prediction" and best is not None:
                y = frame[y_key].get(best) if key == "clear_id_switches" else cur.loc[best, y_key]
                if y is not None and pd.notna(y):
                    ax.plot(cur.loc[best, "recall"], y, "o", color=kw["color"], ms=6, mec="white", mew=0.8,
                            zorder=20 + index)
    for ax, (key, ylabel) in zip(axes, PANELS, strict=True):
        ax.set_xlabel("recall (BEV IoU 0.3)" if key != "prediction" else "recall of 1 s predictions (IoU 0.1)")
        ax.set_ylabel(ylabel)
        ax.set_xlim(0.4, 1.0)
        if key == "clear_id_switches":
            _switch_axis(ax, top_switches)
        else:
            ax.set_ylim(0.0, 1.02)
        ax.grid(alpha=0.3)
    if no_predictions:
        text = "no predictions" if len(no_predictions) == len(curves) else \
            "no predictions:\n" + "\n".join(no_predictions)
        axes[3].text(0.5, 0.5, text, transform=axes[3].transAxes, ha="center", va="center", fontsize=10,
                     color="0.35")
    handles, labels = axes[0].get_legend_handles_labels()
    if handles:
        columns = 2 if len(labels) == 4 else min(len(labels), 3)  # four entries: two even rows
        fig.legend(handles, labels, loc="outside lower center", ncol=columns, fontsize=9, frameon=False,
                   handlelength=3.5)
    # provenance lines can be long (stand-ins are spelled out): wrap them instead of clipping them
    wrapped = "\n".join(textwrap.wrap(notes, 220)) if notes else ""
    caption = "\n".join(textwrap.wrap(CAPTION, 220))
    fig.suptitle(title + (f"\n{wrapped}" if wrapped else "") + f"\n{caption}", fontsize=9)
    return fig
