"""Real against simulated lidar on scene 0: ``results/real_vs_sim/scene0.{md,csv}`` and one figure per detector.

Why this table exists: until KITTI tracking lidar was found for sequence 0000, every lidar number
of the project rested on the simulator. Scene 0 now has both, so each lidar row is run twice on the
same frames with the same labels, poses and settings (``python run.py +experiment=real_vs_sim``), and
the difference real − simulated is the error the simulator stand-in puts into that row.

Rows are the runs found under ``<results>/real_vs_sim/runs`` (their ``metrics.json["row"]`` names the
experiment row); the lidar source of each is read from its own provenance
(``data.lidar_per_scene``), never from its directory name.

MOTA and HOTA carry 95 % bootstrap intervals (:mod:`framework.reports.uncertainty`). With one scene the
units are blocks of frames; the interval of real − simulated is *paired*: both runs are resampled on the
same blocks, so what the two share (how hard each stretch of the scene is) cancels and the interval is
that of the simulator's error itself. It measures only which stretches of scene 0 were scored (blocks
are not independent, so it is optimistic), not how the error would generalise to other scenes.
"""

from __future__ import annotations

import argparse
import io
import math
import sys
from pathlib import Path

import pandas as pd

from framework.evaluation.units import BLOCK_FRAMES
from framework.io import atomic_write_text
from framework.reports.plots import four_panel
from framework.reports.tables import collect_runs
from framework.reports.uncertainty import N_BOOT, SEED, interval, paired_difference

#: Where the experiment's runs are, below the results folder (``conf/experiment/real_vs_sim.yaml``).
RUNS = Path("real_vs_sim") / "runs"
METRICS = ("mota", "motp", "hota", "recall", "precision", "detector_ms_per_frame")
#: Metrics shown with 95 % intervals (real, simulated and the paired difference).
WITH_INTERVALS = ("mota", "hota")
#: Experiment rows in the order of the paper's table, with readable names.
ROW_NAMES = {
    "voxeljones-pdfmht": "VoxelJones / PDFMHT",
    "voxeljones-wo_detectability": "VoxelJones / w/o Detectability",
    "voxeljones-wo_genuity": "VoxelJones / w/o Genuity",
    "voxeljones-subselect": "VoxelJones / subselect environment",
    "voxeljones-ab3dmot": "VoxelJones / AB3DMOT",
    "realsim-pointrcnn_lidar_visibility": "PointRCNN / PDFMHT, lidar visibility",
    "monogrnet-fusion": "mono3d + sparse lidar / PDFMHT",
    "monogrnet-fusion_wo_genuity": "mono3d + sparse lidar / w/o Genuity",
    "monogrnet-fusion_wo_detectability": "mono3d + sparse lidar / w/o Detectability",
}


def _lidar_kind(metrics: dict) -> str:
    kinds = {str(v).split(":")[0].split(" ")[0] for v in metrics.get("data", {}).get("lidar_per_scene", {}).values()}
    return kinds.pop() if len(kinds) == 1 else "mixed"


def collect(results_dir: Path) -> dict[tuple[str, str], tuple[Path, dict]]:
    """(row, "real" | "simulated") → (run dir, metrics) of the experiment's finished runs."""
    out = {}
    for run_dir, metrics in collect_runs(Path(results_dir) / RUNS):
        row, kind = metrics.get("row", ""), _lidar_kind(metrics)
        if row and kind in ("real", "simulated"):
            out[(row, kind)] = (run_dir, metrics)
    return out


def build_table(results_dir: Path) -> pd.DataFrame:
    """One row per experiment row: each metric real, simulated and real − simulated."""
    found = collect(results_dir)
    rows = []
    order = list(ROW_NAMES) + sorted({r for r, _ in found} - set(ROW_NAMES))
    for row in order:
        real, sim = found.get((row, "real")), found.get((row, "simulated"))
        if real is None and sim is None:
            continue
        record = {"row": ROW_NAMES.get(row, row), "detector": (real or sim)[1]["detector"],
                  "scenes": str((real or sim)[1].get("scenes"))}
        for key in METRICS:
            r = float(real[1][key]) if real else math.nan
            s = float(sim[1][key]) if sim else math.nan
            record.update({f"{key}_real": r, f"{key}_sim": s, f"{key}_diff": r - s})
            if key in WITH_INTERVALS:
                record.update(_intervals(real[1] if real else None, sim[1] if sim else None, key))
        record["n_gt"] = (real or sim)[1].get("n_gt")
        rows.append(record)
    return pd.DataFrame(rows)


def _intervals(real: dict | None, sim: dict | None, key: str) -> dict[str, float]:
    """``<key>_{real,sim,diff}_{low,high}``: each run's interval and the paired one of real − simulated (NaN: none)."""
    out = {}
    for part, found in (("real", interval(real, key) if real else None), ("sim", interval(sim, key) if sim else None),
                        ("diff", paired_difference(real, sim, key, 0) if real and sim else None)):
        out[f"{key}_{part}_low"], out[f"{key}_{part}_high"] = (found.low, found.high) if found else (math.nan, math.nan)
    return out


def _fmt(value: float, digits: int = 1, signed: bool = False) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    return f"{value:+.{digits}f}" if signed else f"{value:.{digits}f}"


def _with_ci(row: object, key: str, part: str, digits: int) -> str:
    """The cell of ``key`` ``part`` (real, sim, diff), with its interval in brackets when it has one."""
    signed = part == "diff"
    text = _fmt(getattr(row, f"{key}_{part}"), digits, signed=signed)
    low, high = getattr(row, f"{key}_{part}_low", math.nan), getattr(row, f"{key}_{part}_high", math.nan)
    if text and not (pd.isna(low) or pd.isna(high)):
        text += f" [{_fmt(float(low), digits, signed)}, {_fmt(float(high), digits, signed)}]"
    return text


def to_markdown(table: pd.DataFrame) -> str:
    """The table as a reader wants it: for each metric, real | simulated | real − simulated."""
    labels = {"mota": "MOTA", "motp": "MOTP", "hota": "HOTA", "recall": "recall", "precision": "precision",
              "detector_ms_per_frame": "detector ms/frame"}
    head = ["row"] + [f"{labels[k]} {part}" for k in METRICS for part in ("real", "sim", "Δ")]
    lines = ["# Real against simulated lidar, scene 0 (KITTI tracking sequence 0000, frames 0–152)", "",
             "Each row ran twice on the same frames, labels, ego poses and settings: once on the embedded **real** "
             "HDL-64E sweeps (front half of each sweep, |azimuth| ≤ 90°, which covers the camera's view), once on "
             "PersistBench's **simulated** sweeps (a stand-in). Δ = real − simulated: the error the simulator puts "
             "into the row. MOTA/MOTP/HOTA in percent (CLEAR at BEV IoU 0.3, best threshold per run as the paper); "
             "recall and precision at that threshold; detector ms/frame on this machine (numba compilation "
             "excluded). One scene only (about 200 scored objects). Brackets: 95 % bootstrap intervals over "
             f"{BLOCK_FRAMES}-frame blocks of the scene ({N_BOOT} resamples, seed {SEED}); the Δ interval is paired "
             "(both runs resampled on the same blocks), so a Δ whose interval excludes 0 is a simulator error larger "
             "than the noise of which frames were scored. Blocks are not independent, so the intervals are "
             "optimistic, and they say nothing about other scenes. Made by `python run.py +experiment=real_vs_sim`.",
             "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in table.itertuples(index=False):
        cells = [r.row]
        for key in METRICS:
            digits = 3 if key in ("recall", "precision") else 1
            cells += [_with_ci(r, key, part, digits) for part in ("real", "sim", "diff")]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def draw_figures(results_dir: Path) -> list[Path]:
    """One four-panel figure per detector: every row's real and simulated curves."""
    found = collect(results_dir)
    written = []
    for detector in sorted({m["detector"] for _, m in found.values()}):
        curves = {}
        for (row, kind), (run_dir, metrics) in sorted(found.items()):
            if metrics["detector"] != detector or not (run_dir / "curves.csv").is_file():
                continue
            pred_path = run_dir / "prediction_curves.csv"
            pred = pd.read_csv(pred_path) if pred_path.is_file() and pred_path.stat().st_size > 1 else None
            variant = ROW_NAMES.get(row, row).split(" / ", 1)[-1]
            label = f"{variant}, {kind}{' [STAND-IN]' if kind == 'simulated' else ''}"
            curves[label] = (pd.read_csv(run_dir / "curves.csv"), pred)
        path = Path(results_dir) / "real_vs_sim" / f"four_panel_{detector}.png"
        four_panel(curves, path, title=f"{detector}, scene 0: real against simulated lidar",
                   notes="real = embedded KITTI HDL-64E sweeps of sequence 0000; simulated = PersistBench's stand-in")
        written.append(path)
    return written


def write_real_vs_sim(results_dir: Path) -> pd.DataFrame:
    """Write ``real_vs_sim/scene0.md``, ``.csv`` and the figures; return the table."""
    results_dir = Path(results_dir)
    table = build_table(results_dir)
    buffer = io.StringIO()
    table.to_csv(buffer, index=False)
    atomic_write_text(results_dir / "real_vs_sim" / "scene0.csv", buffer.getvalue())
    atomic_write_text(results_dir / "real_vs_sim" / "scene0.md", to_markdown(table))
    draw_figures(results_dir)
    return table


def main(argv: list[str] | None = None) -> int:
    """``python -m framework.reports.real_vs_sim RESULTS_DIR``: rebuild the table from finished runs."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results_dir", type=Path)
    args = parser.parse_args(argv)
    table = write_real_vs_sim(args.results_dir)
    print(to_markdown(table))
    return 0


if __name__ == "__main__":
    sys.exit(main())
