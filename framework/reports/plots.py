"""The paper's four-panel figure (Figs. 4–6), with recall on every x axis.

Panels: precision at BEV IoU 0.3; close-fit recall (IoU 0.7); cumulative ID switches; precision of
the 1-second-ahead predictions at IoU 0.1. Each tracker variant is one line on every panel, and
each curve's best-MOTA operating point is marked, so the table's number can be found on the plot.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import pandas as pd

from framework.io import atomic_save

PANELS = (
    ("precision", "precision (BEV IoU 0.3)"),
    ("close_fit_recall", "close-fit recall (IoU 0.7)"),
    ("id_switches", "ID switches"),
    ("prediction", "1 s prediction precision (IoU 0.1)"),
)


def four_panel(curves: dict[str, tuple[pd.DataFrame, pd.DataFrame]], path: Path, title: str = "",
               notes: str = "") -> None:
    """Draw one four-panel figure; ``curves`` maps a label to (curves, prediction curves)."""
    fig, axes = plt.subplots(1, 4, figsize=(17, 4.2), constrained_layout=True)
    for label, (cur, pred) in curves.items():
        color = None
        for ax, (key, _) in zip(axes, PANELS, strict=True):
            frame = pred if key == "prediction" else cur
            y_key = "precision" if key == "prediction" else key
            if frame is None or len(frame) == 0:
                continue
            (line,) = ax.plot(frame["recall"], frame[y_key], label=label, color=color, lw=1.4)
            color = line.get_color()
            if key != "prediction" and "mota" in cur and len(cur):
                best = cur["mota"].idxmax()
                ax.plot(cur.loc[best, "recall"], cur.loc[best, y_key], "o", color=color, ms=5)
    for ax, (key, ylabel) in zip(axes, PANELS, strict=True):
        ax.set_xlabel("recall (BEV IoU 0.3)" if key != "prediction" else "recall of 1 s predictions (IoU 0.1)")
        ax.set_ylabel(ylabel)
        ax.set_xlim(0.4, 1.0)
        if key == "id_switches":
            ax.set_yscale("symlog", linthresh=10)  # a no-tracking baseline has thousands, trackers tens
        else:
            ax.set_ylim(0.0, 1.02)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="lower left", fontsize=8)
    # provenance lines can be long (stand-ins are spelled out): wrap them instead of clipping them
    wrapped = "\n".join(textwrap.wrap(notes, 220)) if notes else ""
    fig.suptitle(title + (f"\n{wrapped}" if wrapped else ""), fontsize=9)
    # zlib level 1: a larger file than the default 6, written several times faster (the PNG is every run's)
    atomic_save(path, lambda tmp: fig.savefig(tmp, dpi=110, pil_kwargs={"compress_level": 1}))
    plt.close(fig)
