"""``python run.py mode=report``: gather every ``metrics.json`` into tables and per-detector figures.

Reads only finished runs (``metrics.json`` is written last and atomically, so a crashed run is
never half-counted). Each row carries the paper's MOTA where the paper has that row, and its data
provenance, so stand-in results can never be read as real ones. MOTA and HOTA carry their 95 % bootstrap
interval (:mod:`framework.reports.uncertainty`: over scenes, or over blocks of frames for a run of fewer
than five scenes); a run written before per-unit counts existed has none.
"""

from __future__ import annotations

import io
import json
import logging
from pathlib import Path

import pandas as pd

from framework.evaluation.units import BLOCK_FRAMES, MIN_SCENES
from framework.io import atomic_write_text
from framework.reports.names import run_name
from framework.reports.plots import four_panel
from framework.reports.row_names import row_names
from framework.reports.uncertainty import N_BOOT, SEED, interval

log = logging.getLogger(__name__)

PAPER_VALUES = Path(__file__).with_name("paper_values.csv")
PAPER_SCENES = [[0, 0, 153], [1, 181, 447], [2, 0, 233], [3, 0, 144], [4, 0, 314], [5, 0, 296], [6, 0, 270],
                [7, 0, 799], [8, 0, 390], [9, 0, 802]]
COLUMNS = ["detector", "tracker", "variant", "scenes", "paper_row", "paper_mota", "mota", "motp", "hota", "idf1",
           "id_switches", "clear_id_switches", "recall", "precision", "threshold", "n_gt", "tracker_fps", "data",
           "embedded", "run_dir", "mota_low", "mota_high", "hota_low", "hota_high", "ci_units"]


#: Keys every finished run's metrics.json has; a file without them is skipped with a warning.
REQUIRED_KEYS = ("detector", "tracker", "mota", "scenes")


def paper_values() -> pd.DataFrame:
    """The paper's table as (detector, tracker, variant) → row name and MOTA."""
    table = pd.read_csv(PAPER_VALUES, comment="#", dtype={"variant": str}, keep_default_na=False)
    table["paper_mota"] = table["paper_mota"].astype(float)
    return table


def collect_runs(results_dir: Path) -> list[tuple[Path, dict]]:
    """Every finished run below ``results_dir`` (sorted by path, so reports are deterministic)."""
    runs = []
    for path in sorted(Path(results_dir).rglob("metrics.json")):
        if any(part.startswith(".staging-") for part in path.parts):
            continue  # a run still being written (framework.run_dir)
        try:
            metrics = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
            log.warning("skipping unreadable %s: %s", path, error)
            continue
        missing = [key for key in REQUIRED_KEYS if not isinstance(metrics, dict) or key not in metrics]
        if missing:
            log.warning("skipping %s: not a PersistBench result (no %s)", path, ", ".join(missing))
            continue
        runs.append((path.parent, metrics))
    return runs


def lidar_label(data: dict) -> str:
    """Which lidar each scene used, in a few words ("" without lidar): real, simulated [STAND-IN], or per scene."""
    per_scene = data.get("lidar_per_scene") or {}
    kinds = {scene: str(text).split(":")[0].split(" ")[0] for scene, text in per_scene.items()}
    used = {k for k in kinds.values() if k != "none"}
    if not used:
        return ""
    if used == {"real"} and set(kinds.values()) == {"real"}:
        return "real lidar"
    if used == {"simulated"} and set(kinds.values()) == {"simulated"}:
        return "simulated lidar [STAND-IN]"

    def scenes(kind: str) -> str:
        names = sorted(s for s, k in kinds.items() if k == kind)
        return ", ".join(names) if len(names) <= 3 else f"{len(names)} scenes"

    parts = [f"{'simulated [STAND-IN]' if kind == 'simulated' else kind} lidar for {scenes(kind)}"
             for kind in ("real", "simulated", "none") if kind in kinds.values()]
    return "; ".join(parts)


#: What a report says of a run whose code identity is not the current code's (:func:`is_current_code`).
OLDER_CODE = " [older code: rerun to refresh]"


def is_current_code(metrics: dict) -> bool:
    """Whether a finished run was made by the code that is running now (same version, sources, plugins).

    Every source edit changes the digest, so after an edit every run is "older code" until rerun — which
    is what the run cache would do too (a rerun of the same command recomputes it). The mark is
    conservative on purpose: a number shown without it is what the current code and inputs give.
    """
    from framework.identity import current_code_identity

    stored = (metrics.get("identity") or {}).get("code")
    return stored == current_code_identity()


def _data_label(metrics: dict) -> str:
    data = metrics.get("data", {})
    stand_ins = data.get("stand_ins", [])
    label = data.get("detections", "")
    if data.get("embedded") is not True:
        label += " [NOT the embedded data]"
    if not is_current_code(metrics):
        label += OLDER_CODE
    if lidar_label(data):
        label += f"; {lidar_label(data)}"
    return label + (f" (stand-ins: {', '.join(stand_ins)})" if stand_ins else "")


def build_table(runs: list[tuple[Path, dict]], results_dir: Path) -> pd.DataFrame:
    """One row per run, with the paper's value beside it when the run used the paper's scenes."""
    paper = paper_values().set_index(["detector", "tracker", "variant"])
    rows = []
    for run_dir, m in runs:
        key = (m["detector"], m["tracker"], m.get("variant", ""))
        on_paper_scenes = m.get("scenes") == PAPER_SCENES
        paper_row, paper_mota = "", float("nan")
        # The paper's value only beside a run on the paper's scenes whose every input file is an unmodified
        # embedded one (metrics.json["data"]["embedded"], framework.identity.embedded_status).
        if on_paper_scenes and key in paper.index and m.get("data", {}).get("embedded") is True:
            paper_row, paper_mota = paper.loc[key, "paper_row"], float(paper.loc[key, "paper_mota"])
        rows.append({
            **{k: m.get(k) for k in COLUMNS if k in m},
            "variant": m.get("variant", ""),
            "scenes": "paper" if on_paper_scenes else f"{len(m.get('scenes', []))} custom",
            "paper_row": paper_row, "paper_mota": paper_mota,
            "data": _data_label(m),
            "embedded": m.get("data", {}).get("embedded") is True,
            "run_dir": str(run_dir.relative_to(results_dir)) if run_dir.is_relative_to(results_dir) else str(run_dir),
            **_intervals(m),
        })
    table = pd.DataFrame(rows, columns=COLUMNS)
    return table.sort_values(["detector", "tracker", "variant", "run_dir"], kind="stable").reset_index(drop=True)


def _intervals(metrics: dict) -> dict:
    """``mota_low … hota_high`` (NaN without per-unit counts) and ``ci_units`` of one run."""
    out: dict = {"ci_units": ""}
    for key in ("mota", "hota"):
        ci = interval(metrics, key)
        out[f"{key}_low"], out[f"{key}_high"] = (ci.low, ci.high) if ci else (float("nan"), float("nan"))
        if ci:
            out["ci_units"] = f"{ci.n_units} {ci.units}"
    return out


def to_markdown(table: pd.DataFrame) -> str:
    """A readable markdown table (numbers rounded as the paper prints them)."""
    shown = table.drop(columns=["run_dir", "embedded", "mota_low", "mota_high", "hota_low", "hota_high"]).copy()
    for col in ("paper_mota", "mota", "motp", "hota", "idf1"):
        shown[col] = shown[col].map(lambda v: "" if pd.isna(v) else f"{v:.1f}")
    for col in ("mota", "hota"):
        ci = [("" if pd.isna(lo) or pd.isna(hi) else f" [{lo:.1f}, {hi:.1f}]")
              for lo, hi in zip(table[f"{col}_low"], table[f"{col}_high"], strict=True)]
        shown[col] = [f"{v}{c}" if v else v for v, c in zip(shown[col], ci, strict=True)]
    shown = shown.rename(columns={"ci_units": "CI over"})
    for col in ("recall", "precision", "threshold"):
        shown[col] = shown[col].map(lambda v: "" if pd.isna(v) else f"{v:.3f}")
    shown["tracker_fps"] = shown["tracker_fps"].map(lambda v: "" if pd.isna(v) else f"{v:.0f}")
    header = "| " + " | ".join(shown.columns) + " |\n|" + "---|" * len(shown.columns) + "\n"
    body = "".join("| " + " | ".join(str(v) for v in row) + " |\n" for row in shown.itertuples(index=False))
    return (
        "# PersistBench results\n\nMOTA and MOTP in percent, CLEAR at BEV IoU 0.3, best score threshold per run "
        "(as the paper). `paper_mota` is Table II of Motro & Ghosh 2019 where the run used the paper's scenes. "
        f"MOTA and HOTA brackets: 95 % bootstrap interval (percentile, {N_BOOT} resamples, seed {SEED}) over the "
        f"run's scenes, or over {BLOCK_FRAMES}-frame blocks within its scenes when it has fewer than {MIN_SCENES} "
        "(`CI over`); a block interval only says which stretches of those scenes were scored and is optimistic. "
        "The `data` column says what each run's inputs are; stand-ins are marked.\n\n" + header + body
    )


#: Detectors drawn in one four-panel figure: the paper's MonoGRNet block compares the camera alone
#: with the camera fused with sparse lidar, so they share ``four_panel_camera_fusion.png``.
FIGURE_GROUPS = {"mono3d": "camera_fusion", "monogrnet": "camera_fusion", "fusion": "camera_fusion"}


def write_report(results_dir: Path) -> pd.DataFrame:
    """Write ``table.md``, ``table.csv`` and one four-panel figure per detector group into ``results_dir``."""
    results_dir = Path(results_dir)
    runs = collect_runs(results_dir)
    table = build_table(runs, results_dir)
    buffer = io.StringIO()
    table.to_csv(buffer, index=False)
    atomic_write_text(results_dir / "table.csv", buffer.getvalue())
    atomic_write_text(results_dir / "table.md", to_markdown(table))
    draw_figures(runs, results_dir)
    return table


def draw_figures(runs: list[tuple[Path, dict]], results_dir: Path) -> None:
    """One four-panel figure per detector group (:data:`FIGURE_GROUPS`) of the paper-scene runs."""
    runs = [(d, m) for d, m in runs if m.get("scenes") == PAPER_SCENES] or runs
    group_of = {m["detector"]: FIGURE_GROUPS.get(m["detector"], m["detector"]) for _, m in runs}
    for group in sorted(set(group_of.values())):
        members = {d for d, g in group_of.items() if g == group}
        curves = {}
        for run_dir, m in runs:
            if m["detector"] not in members or not (run_dir / "curves.csv").is_file():
                continue
            label = run_name(m, with_detector=len(members) > 1, rows=row_names())
            if label in curves:
                label += f" [{run_dir.name}]"
            pred_path = run_dir / "prediction_curves.csv"
            pred = pd.read_csv(pred_path) if pred_path.is_file() else None
            curves[label] = (pd.read_csv(run_dir / "curves.csv"), pred)
        provenance = {_data_label(m) for _, m in runs if m["detector"] in members}
        four_panel(curves, results_dir / f"four_panel_{group}.png", title=f"detector {' + '.join(sorted(members))}",
                   notes="; ".join(sorted(provenance)))
