"""Readable names of runs for figure legends: the paper's row name when a run is a paper row, else a short one.

Why: a legend of raw override strings ("pdfmht detectability=false,genuity=false") makes the reader decode
the config; the paper names its rows ("PointRCNN / w/o Genuity") and a run that is one of them
(``conf/row/*.yaml``, :mod:`framework.rows`) is labelled so. Other runs get the tracker's name and their
settings in words ("PDFMHT w/o detectability, genuity").
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import yaml

#: Display names of the framework's detectors and trackers (others keep their plugin name).
DETECTOR_NAMES = {"pointrcnn": "PointRCNN", "voxeljones": "Voxel Jones", "mono3d": "MonoGRNet stand-in",
                  "fusion": "MonoGRNet + sparse lidar"}
TRACKER_NAMES = {"pdfmht": "PDFMHT", "ab3dmot": "AB3DMOT", "none": "no tracking"}


#: The paper rows (``conf/row/*.yaml``, as :data:`framework.rows.CONF_ROW`; read here as plain YAML, because
#: this module is imported by the runner and :mod:`framework.rows` imports the config, which imports the runner).
CONF_ROW = Path(__file__).resolve().parents[2] / "conf" / "row"


@functools.cache
def paper_row_name(row: str) -> str:
    """The paper's name of the row ``conf/row/<row>.yaml`` (``row.paper_row``), "" when there is none."""
    if not row:
        return ""
    try:
        text = yaml.safe_load((CONF_ROW / f"{row}.yaml").read_text()) or {}
    except (OSError, yaml.YAMLError):
        return ""
    return str((text.get("row") or {}).get("paper_row", "") or "") if isinstance(text, dict) else ""


def _split_variant(variant: str) -> list[str]:
    """``a=1,b=['0','1'],c=x`` → ``["a=1", "b=['0','1']", "c=x"]`` (commas inside brackets kept)."""
    parts, depth, current = [], 0, ""
    for ch in variant:
        depth += 1 if ch in "[(" else -1 if ch in "])" else 0
        if ch == "," and depth == 0:
            parts.append(current)
            current = ""
        else:
            current += ch
    return [p for p in [*parts, current] if p]


def short_name(tracker: str, variant: str = "") -> str:
    """The tracker's name and its settings in words: ``PDFMHT w/o detectability, genuity``."""
    without, others = [], []
    for part in _split_variant(variant or ""):
        key, _, value = part.partition("=")
        key = key.removeprefix("tracker.").removeprefix("detector.")
        if value.lower() == "false":
            without.append(key)
        elif value.lower() == "true":
            others.append(f"with {key}")
        else:
            others.append(f"{key} {value}")
    words = ([f"w/o {', '.join(without)}"] if without else []) + others
    return " ".join([TRACKER_NAMES.get(tracker, tracker), *words]) if not others else \
        f"{TRACKER_NAMES.get(tracker, tracker)} {'; '.join(words)}"


def run_name(metrics: dict[str, Any], with_detector: bool = False,
             rows: dict[tuple[str, str, str], str] | None = None) -> str:
    """The legend name of a run: its paper row name, else a short one.

    The row is ``metrics["row"]`` (a run started with ``+row=<name>``) or, given ``rows`` (
    :func:`framework.reports.row_names.row_names`: (detector, tracker, variant) → paper name), the row whose
    settings the run has (the equivalent command line of a row).
    """
    detector, tracker, variant = metrics.get("detector", ""), metrics.get("tracker", ""), metrics.get("variant") or ""
    paper = paper_row_name(str(metrics.get("row") or "")) or (rows or {}).get((detector, tracker, variant))
    if paper:
        return paper
    name = short_name(tracker, variant)
    return f"{DETECTOR_NAMES.get(detector, detector)} / {name}" if with_detector else name


__all__ = ["DETECTOR_NAMES", "TRACKER_NAMES", "paper_row_name", "run_name", "short_name"]
