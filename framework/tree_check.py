"""``python run.py mode=check dataset.root=<dir>``: validate a KITTI tracking tree before a long run.

Why: a malformed line in sequence 19's labels should be found in two seconds, not after an hour of
VoxelJones. Every file the runner would read is opened with the runner's own parsers, so "ok" here
means the run will read it; a malformed file is reported with the parser's one-line message (file,
line, what was expected). Velodyne folders are checked by listing and file size (a ``.bin`` is
float32 × 4 per point), not by reading every sweep.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from framework.errors import PersistBenchError
from framework.kitti.calib import read_calibration
from framework.kitti.detections import read_2d_detections, read_detections
from framework.kitti.labels import read_tracking_labels
from framework.kitti.layout import KittiTrackingRoot
from framework.kitti.poses import ego_poses_path, load_ego_poses

#: Bytes per velodyne point (x, y, z, reflectance as float32).
POINT_BYTES = 16


@dataclass
class TreeReport:
    """One row per sequence (``table``) and every problem found (``errors``)."""

    table: pd.DataFrame
    errors: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True when nothing is malformed or inconsistent."""
        return not self.errors


def _try(cell: dict, column: str, errors: list[str], action, *args: object) -> object:
    try:
        value = action(*args)
    except PersistBenchError as error:
        cell[column] = "MALFORMED"
        errors.append(str(error))
        return None
    return value


def _sequences(root: KittiTrackingRoot) -> list[int]:
    found = set(root.sequences())
    for folder in ("calib", "poses", "oxts"):
        for path in (root.root / "training" / folder).glob("[0-9][0-9][0-9][0-9].txt"):
            found.add(int(path.stem))
    return sorted(found)


def _velodyne(root: KittiTrackingRoot, sequence: int, errors: list[str]) -> str:
    folder = root.root / "training" / "velodyne" / f"{sequence:04d}"
    if not folder.is_dir():
        return "-"
    sweeps = sorted(folder.glob("*.bin"))
    bad = [p for p in sweeps if p.stat().st_size % POINT_BYTES or p.stat().st_size == 0]
    for path in bad[:3]:
        errors.append(f"{path}: expected float32 x, y, z, reflectance ({POINT_BYTES} bytes per point), "
                      f"got {path.stat().st_size} bytes")
    return f"{len(sweeps)} sweeps" + (f", {len(bad)} MALFORMED" if bad else "")


def check_tree(root_path: str | Path) -> TreeReport:
    """Check every sequence's labels, calibration, ego poses, velodyne and detection folders."""
    root = KittiTrackingRoot(root_path)
    errors: list[str] = []
    detection_dirs = sorted(p for p in (root.root / "detections").glob("*") if p.is_dir())
    rows = []
    for sequence in _sequences(root):
        cell: dict = {"sequence": f"{sequence:04d}"}
        labels = None
        if root.label_path(sequence).is_file():
            labels = _try(cell, "labels", errors, read_tracking_labels, root.label_path(sequence))
            if labels is not None:
                cell["labels"] = f"{len(labels)} frames" if labels else "empty"
        else:
            cell["labels"] = "-"
        if root.calib_path(sequence).is_file():
            if _try(cell, "calib", errors, read_calibration, root.calib_path(sequence)) is not None:
                cell["calib"] = "ok"
        else:
            cell["calib"] = "MISSING"
            errors.append(f"{root.calib_path(sequence)}: calibration file not found")
        poses = None
        if ego_poses_path(root.root, sequence).is_file():
            poses = _try(cell, "ego poses", errors, load_ego_poses, root.root, sequence)
            if poses is not None:
                cell["ego poses"] = f"{len(poses)} ({ego_poses_path(root.root, sequence).parent.name})"
        else:
            cell["ego poses"] = "MISSING"
            errors.append(f"{root.root / 'training'}: no poses/{sequence:04d}.txt or oxts/{sequence:04d}.txt")
        if labels and poses is not None and max(labels) >= len(poses):
            errors.append(f"{ego_poses_path(root.root, sequence)}: {len(poses)} poses, but labels reach frame "
                          f"{max(labels)}")
            cell["ego poses"] += " TOO FEW"
        cell["velodyne"] = _velodyne(root, sequence, errors)
        for folder in detection_dirs:
            column = f"det: {folder.name}"
            if not (folder / f"{sequence:04d}.txt").is_file() and not (folder / f"{sequence:04d}").is_dir():
                cell[column] = "-"
                continue
            if "2d" in folder.name:  # image-only boxes (e.g. rrc_2d_car): one csv per sequence
                found = _try(cell, column, errors, read_2d_detections, folder / f"{sequence:04d}.txt")
            else:
                found = _try(cell, column, errors, read_detections, folder, sequence)
            if found is not None:
                cell[column] = f"{sum(1 for v in found.values() if len(v.score))} frames"
        rows.append(cell)
    table = pd.DataFrame(rows).fillna("-")
    return TreeReport(table, errors)


def format_report(report: TreeReport, root: str | Path) -> str:
    """The table, then one line per problem, then the verdict."""
    lines = [f"KITTI tree {root}", report.table.to_string(index=False)]
    if report.errors:
        lines += ["", f"{len(report.errors)} problem(s):", *(f"  {e}" for e in report.errors), "", "check FAILED"]
    else:
        lines += ["", "check passed: every file present parses"]
    return "\n".join(lines)
