"""``mode=export``: a finished run's estimates as a KITTI tracking benchmark submission folder.

Why: the benchmark server and the devkit take one file per sequence, ``<out>/data/NNNN.txt``, of KITTI
tracking rows (``frame id type truncated occluded alpha x1 y1 x2 y2 h w l x y z rotation_y score``), and
they score every row: there is no threshold sweep. So the submission keeps the rows whose score is at or
above the run's chosen threshold (``metrics.json["threshold"]``, the best-MOTA operating point of the paper
evaluation). The rows are the run's ``estimates/`` rows unchanged: the tracker's full estimate, with its
heights and 2-D boxes (:mod:`framework.estimates`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from framework.errors import ConfigError, InputError
from framework.estimates import EstimateTable
from framework.io import atomic_write_text
from framework.kitti.parsing import read_text

SCORE_COLUMN = 17


def read_run(run_dir: Path) -> dict[str, Any]:
    """``metrics.json`` of a finished run, refused in one line when ``run_dir`` is not one."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ConfigError(f"export.run={run_dir}: no such run directory (a results/runs/<detector>/<tracker> "
                          "folder with metrics.json and estimates/)")
    path = run_dir / "metrics.json"
    if not path.is_file():
        raise InputError(path, "metrics.json of a finished run (is export.run a run directory?)")
    try:
        metrics = json.loads(path.read_text())
    except ValueError as error:
        raise InputError(path, f"valid JSON ({error})") from None
    if not isinstance(metrics, dict) or not isinstance(metrics.get("scenes"), list):
        raise InputError(path, "a run's metrics with a 'scenes' list")
    return metrics


def run_threshold(metrics: dict[str, Any], path: Path) -> float:
    """The run's chosen score threshold, refused when the run has none (no estimate at all)."""
    threshold = metrics.get("threshold")
    if isinstance(threshold, bool) or not isinstance(threshold, int | float) or threshold != threshold:
        raise InputError(path, f"a numeric 'threshold' (the run's chosen operating point), got {threshold!r}")
    return float(threshold)


def export_run(run_dir: Path, out: Path) -> dict[str, Any]:
    """Write ``out/data/NNNN.txt`` for every sequence of the run; returns a summary for the console.

    Every estimates file is read with :meth:`EstimateTable.read_kitti_text` first, so a damaged file is
    refused naming its line; the rows kept are its text lines with score >= the run's threshold.
    """
    run_dir, out = Path(run_dir), Path(out)
    metrics = read_run(run_dir)
    threshold = run_threshold(metrics, run_dir / "metrics.json")
    sequences = sorted({int(scene[0]) for scene in metrics["scenes"]})
    kept = total = 0
    for sequence in sequences:
        path = run_dir / "estimates" / f"{sequence:04d}.txt"
        EstimateTable.read_kitti_text(path)  # validates every line (InputError naming file and line)
        lines = [line for line in read_text(path).splitlines() if line.strip()]
        rows = [line for line in lines if float(line.split()[SCORE_COLUMN]) >= threshold]
        atomic_write_text(out / "data" / f"{sequence:04d}.txt", "".join(f"{line}\n" for line in rows))
        kept, total = kept + len(rows), total + len(lines)
    return {"sequences": sequences, "threshold": threshold, "rows": kept, "rows_in_run": total, "out": out}
