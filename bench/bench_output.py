"""The plain-text table ``bench/run.py`` prints from its results (one line per figure)."""

from __future__ import annotations

from typing import Any


def _number(value: float) -> str:
    """Three significant digits or so, whatever the magnitude (5599 frames/s and 0.21 s in one column)."""
    if value >= 100:
        return f"{value:,.0f}"
    if value >= 10:
        return f"{value:.1f}"
    return f"{value:.2f}"


def figure_note(figure: dict[str, Any]) -> str:
    """What follows a figure's numbers in the table: its clean per-frame time, and NOISY."""
    parts = []
    if "clean_us_per_frame" in figure:
        parts.append(f"clean {_number(figure['clean_us_per_frame'])} µs/frame")
    if figure.get("noisy"):
        parts.append("NOISY (load above the cores)")
    return "  " + "; ".join(parts) if parts else ""


def format_table(results: dict[str, Any]) -> str:
    """The figures as a plain-text table: one line per figure, errors in place of numbers; after the numbers
    the trackers' clean per-frame figure and ``NOISY`` where the load exceeded the cores."""
    rows = [("part", "figure", "unit", "median", "min", "max", "n")]
    notes = [""]
    for part, data in results["parts"].items():
        if "error" in data:
            rows.append((part, "-", "-", f"ERROR {data['error'].splitlines()[0][:70]}", "", "", ""))
            notes.append("")
            continue
        for name, figure in data["figures"].items():
            if "error" in figure:
                rows.append((part, name, data["unit"], f"ERROR {figure['error'].splitlines()[0][:70]}", "", "", ""))
            else:
                rows.append((part, name, data["unit"], _number(figure["median"]), _number(figure["min"]),
                             _number(figure["max"]), str(figure["repeats"])))
            notes.append(figure_note(figure))
    widths = [max(len(row[i]) for row in rows if not row[3].startswith("ERROR") or i < 3) for i in range(7)]
    lines = []
    for row, note in zip(rows, notes, strict=True):
        if row[3].startswith("ERROR"):
            lines.append("  ".join(cell.ljust(w) for cell, w in zip(row[:3], widths[:3], strict=True)) + "  " + row[3])
        else:
            lines.append("  ".join(cell.ljust(w) if i < 3 else cell.rjust(w)
                                   for i, (cell, w) in enumerate(zip(row, widths, strict=True))) + note)
    lines.insert(1, "-" * len(lines[0]))
    block = results["parts"].get("block", {})
    if "speedup_2_jobs" in block:
        how = "one Hydra multirun" if block["method"] == "command" else "separate run.py processes"
        lines.append(f"block: 2 jobs vs 1: {block['speedup_2_jobs']:.2f}× speed-up of the median ({how})")
    return "\n".join(lines)
