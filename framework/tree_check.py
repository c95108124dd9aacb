"""``python run.py mode=check dataset.root=<dir>``: validate a KITTI tracking tree before a long run.

Why: a malformed line in sequence 19's labels should be found in two seconds, not after an hour of
VoxelJones. Every file the runner would read is opened with the runner's own parsers, so "ok" here
means the run will read it; a malformed file is reported with the parser's one-line message (file,
line, what was expected). The check knows the selected scenes (``dataset.scenes``, the paper's by
default), so it also reports what a run of those scenes needs and the tree lacks: a label file, a
calibration, enough ego poses, every sweep of a scene when ``training/velodyne`` exists.

Every problem is listed, not only the first: each file is checked on its own and any failure to read
it (a malformed line, a directory, a broken symlink, a symlink loop, no permission) becomes one
problem line naming the file. Velodyne folders are checked by listing and file size (a ``.bin`` is
float32 × 4 per point, under :data:`~framework.kitti.lidar.MAX_SWEEP_BYTES`), not by reading every sweep.
"""

from __future__ import annotations

import os
import re
import stat
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from framework.errors import InputError, PersistBenchError
from framework.kitti.calib import read_calibration
from framework.kitti.detections import read_2d_detections, read_detections
from framework.kitti.labels import read_tracking_labels
from framework.kitti.layout import KittiTrackingRoot, check_scenes
from framework.kitti.lidar import COMPRESSED_SUFFIX, POINT_BYTES, sweep_size
from framework.kitti.poses import ego_poses_path, load_ego_poses, read_oxts, read_poses

#: Malformed sweeps reported one by one per folder; the rest are counted in one line.
SWEEPS_LISTED = 3

_SWEEP = re.compile(r"^(\d{6})\.bin(?:\.xz)?$")  # plain, or xz-compressed (the embedded sweeps)


@dataclass
class TreeReport:
    """One row per sequence (``table``), every problem found (``errors``) and what the run would do (``notes``)."""

    table: pd.DataFrame
    errors: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True when nothing is malformed, inconsistent or missing for the selected scenes."""
        return not self.errors


class _Problems(list):
    """The problem lines, in order, each once (two checks may reach the same unreadable file)."""

    def add(self, line: str) -> None:
        if line not in self:
            self.append(line)


def _message(error: Exception, path: Path | None) -> str:
    """One line for an expected failure: the parser's message, or an ``OSError`` naming the file."""
    if isinstance(error, PersistBenchError):
        return str(error)
    assert isinstance(error, OSError)
    where = error.filename or path
    return f"{where}: cannot read ({error.strerror or error})"


def _call(path: Path | None, action: Callable[..., Any], *args: object) -> tuple[Any, str | None]:
    """``(action(*args), None)``, or ``(None, message)`` when it raises a project error or an ``OSError``."""
    try:
        return action(*args), None
    except (PersistBenchError, OSError) as error:
        return None, _message(error, path)


def _lexists(path: Path) -> bool:
    """True for anything at ``path``, a broken symlink or a symlink loop included (``exists`` says False)."""
    return os.path.lexists(path)


def _scene_name(sequence: int, first: int, end: int | None) -> str:
    """A scene as the ``S:A-B`` spec form (``S:A-?`` when its end is not known)."""
    return f"{sequence}:{first}-{'?' if end is None else end}"


def _needed_by(scenes: list[tuple[int, int | None]], sequence: int) -> str:
    """``scene 3:0-144 needs it``: why a missing file is a problem."""
    names = ", ".join(_scene_name(sequence, a, b) for a, b in scenes)
    return f"scene {names} needs it" if len(scenes) == 1 else f"scenes {names} need it"


def _tree_sequences(root: KittiTrackingRoot, problems: _Problems) -> set[int]:
    """Sequences with a label, calibration, poses or OXTS file."""
    found: set[int] = set()
    for folder in ("label_02", "calib", "poses", "oxts"):
        directory = root.training / folder
        if not directory.is_dir():
            continue
        try:
            names = [p.name for p in directory.iterdir()]
        except OSError as error:
            problems.add(_message(error, directory))
            continue
        found.update(int(name[:4]) for name in names if re.fullmatch(r"\d{4}\.txt", name))
    return found


def _check_labels(root: KittiTrackingRoot, sequence: int, scenes: list[tuple[int, int | None]], cell: dict,
                  problems: _Problems, unreadable: set[Path]) -> dict | None:
    """Labels with the run's parser (repeated ids included); a selected scene's missing file is a problem.

    Anything at the path is parsed, even when it is no regular file: a directory, a broken symlink
    or a loop named ``NNNN.txt`` is what the run would trip over, and the parser says which.
    """
    path = root.label_path(sequence)
    if not _lexists(path):
        if scenes:
            cell["labels"] = "MISSING"
            problems.add(f"{path}: label file not found; {_needed_by(scenes, sequence)}")
            unreadable.add(path)
        else:
            cell["labels"] = "-"
        return None
    labels, error = _call(path, read_tracking_labels, path)
    if error is not None:
        cell["labels"] = "MALFORMED"
        problems.add(error)
        unreadable.add(path)
        return None
    cell["labels"] = f"{len(labels)} frames"
    if any(end is not None and end > len(labels) for _, end in scenes):
        cell["labels"] += " TOO FEW"  # the frame-range problem itself comes from check_scenes
    return labels


def _check_calib(root: KittiTrackingRoot, sequence: int, scenes: list[tuple[int, int | None]], needed: bool,
                 cell: dict, problems: _Problems) -> None:
    """Calibration with the run's parser; missing is a problem when labels or a selected scene need it."""
    path = root.calib_path(sequence)
    if _lexists(path):
        _, error = _call(path, read_calibration, path)
        cell["calib"] = "ok" if error is None else "MALFORMED"
        if error is not None:
            problems.add(error)
    elif needed:
        cell["calib"] = "MISSING"
        problems.add(f"{path}: calibration file not found" + (f"; {_needed_by(scenes, sequence)}" if scenes else ""))
    else:
        cell["calib"] = "-"


def _check_poses(root: KittiTrackingRoot, sequence: int, scenes: list[tuple[int, int | None]], labels: dict | None,
                 needed: bool, cell: dict, problems: _Problems) -> None:
    """Ego poses as the run reads them (raw OXTS first, else the poses file), and enough of them."""
    oxts, derived = root.oxts_path(sequence), root.poses_path(sequence)
    readable = [p for p in (oxts, derived) if p.is_file()]
    for path, reader in ((oxts, read_oxts), (derived, read_poses)):
        if _lexists(path) and not path.is_file():  # a directory, a broken symlink, a loop: the run skips it
            _, error = _call(path, reader, path)
            fallback = f" (the run ignores it and reads {readable[0]})" if readable else ""
            problems.add(f"{error or f'{path}: expected a file'}{fallback}")
            cell["ego poses"] = "MALFORMED"
    if not readable:
        if "ego poses" not in cell:
            cell["ego poses"] = "MISSING" if needed else "-"
            if needed:
                problems.add(f"{root.training}: no poses/{sequence:04d}.txt or oxts/{sequence:04d}.txt"
                             + (f"; {_needed_by(scenes, sequence)}" if scenes else ""))
        return
    path = ego_poses_path(root.root, sequence)
    poses, error = _call(path, load_ego_poses, root.root, sequence)
    if error is not None:
        cell["ego poses"] = "MALFORMED"
        problems.add(error)
        return
    cell["ego poses"] = f"{len(poses)} ({path.parent.name})"
    short = [(a, b) for a, b in scenes if b is not None and b > len(poses)]
    if short:  # the run's own test (runner.load_scene): poses up to the scene's last frame
        a, b = max(short, key=lambda s: s[1])
        problems.add(f"{path}: {len(poses)} ego poses; scene {_scene_name(sequence, a, b)} needs frames up to "
                     f"{b - 1}")
        cell["ego poses"] += " TOO FEW"
    elif labels and max(labels) >= len(poses):
        problems.add(f"{path}: {len(poses)} poses, but labels reach frame {max(labels)}")
        cell["ego poses"] += " TOO FEW"


#: What ``dataset.lidar=auto`` does for a sequence without a complete sweep folder (``{what}``: which).
_AUTO_FALLBACK = ("dataset.lidar=auto uses the SIMULATED stand-in for {what} (no lidar when neither detector nor "
                  "tracker needs lidar), and dataset.lidar=real refuses the run")


def _velodyne_folders(root: KittiTrackingRoot, problems: _Problems, notes: list[str]) -> dict[int, list[str]] | None:
    """Sweep file names per sequence folder of ``training/velodyne``, or None when there is no such folder.

    ``dataset.lidar=auto`` (the default) decides per sequence
    (:class:`framework.lidar.sources.AutoLidar`): real sweeps only when ``velodyne/NNNN`` has a
    usable ``.bin`` for every frame of the sequence's selected scenes, else the simulator when
    something needs lidar, else none. An empty folder is still reported: whoever made it expected
    real sweeps, and would get stand-ins.
    """
    velodyne = root.training / "velodyne"
    if not velodyne.is_dir():
        if _lexists(velodyne):
            problems.add(f"{velodyne}: expected a folder of NNNN/NNNNNN.bin sweeps, found a file or a broken link; "
                         "dataset.lidar=auto ignores it")
        notes.append(f"lidar: no {velodyne}; dataset.lidar=auto uses the SIMULATED stand-in for every scene (no lidar "
                     "when neither detector nor tracker needs lidar)")
        return None
    folders: dict[int, list[str]] = {}
    try:
        for sub in sorted(velodyne.iterdir()):
            if re.fullmatch(r"\d{4}", sub.name) and sub.is_dir():
                folders[int(sub.name)] = sorted(p.name for p in sub.iterdir() if _SWEEP.match(p.name))
    except OSError as error:
        problems.add(_message(error, velodyne))
    if not any(folders.values()):
        problems.add(f"{velodyne}: empty folder (no NNNN/NNNNNN.bin sweeps); "
                     + _AUTO_FALLBACK.format(what="every scene"))
        return {}
    return folders


def _usable(path: Path) -> bool:
    """What ``dataset.lidar=auto`` counts as a sweep: a non-empty regular file of whole points."""
    try:
        info = path.stat()
    except OSError:
        return False
    whole = info.st_size % POINT_BYTES == 0 or path.name.endswith(COMPRESSED_SUFFIX)
    return stat.S_ISREG(info.st_mode) and info.st_size > 0 and whole


def _check_velodyne(root: KittiTrackingRoot, sequence: int, scenes: list[tuple[int, int | None]],
                    folders: dict[int, list[str]], problems: _Problems, report_gaps: bool) -> tuple[str, str]:
    """The sequence's velodyne and ``lidar (auto)`` cells; malformed sweeps and incomplete scenes are problems."""
    folder = root.training / "velodyne" / f"{sequence:04d}"
    names = folders.get(sequence, [])
    bad: list[str] = []
    for name in names:
        _, error = _call(folder / name, sweep_size, folder / name)
        if error is not None:
            bad.append(error)
    for line in bad[:SWEEPS_LISTED]:
        problems.add(line)
    if len(bad) > SWEEPS_LISTED:
        problems.add(f"{folder}: {len(bad) - SWEEPS_LISTED} more malformed sweeps")
    present = {int(name[:6]) for name in names}
    usable = {int(name[:6]) for name in names if _usable(folder / name)}
    missing_total, complete = 0, True
    for first, end in scenes:
        if end is None:
            complete = False  # the label file cannot say how long the scene is; reported there
            continue
        missing_total += sum(1 for f in range(first, end) if f not in present)  # no file at all (the cell)
        missing = [f for f in range(first, end) if f not in usable]  # what auto counts
        if missing:
            complete = False
            if report_gaps and sequence in folders:  # sequences without a folder make one line (check_tree)
                problems.add(f"{folder}: {end - first - len(missing)} of {end - first} sweeps (first missing or "
                             f"unusable: {missing[0]:06d}.bin) for scene {_scene_name(sequence, first, end)}; "
                             + _AUTO_FALLBACK.format(what=f"sequence {sequence:04d}"))
    kind = "-" if not scenes else "real" if complete else "simulated/none"
    if sequence not in folders:
        return ("no folder" if scenes and folders else "-"), kind
    if not names and not missing_total:
        return "-", kind
    text = f"{len(names)} sweep{'' if len(names) == 1 else 's'}" + (f", {len(bad)} MALFORMED" if bad else "")
    return text + (f", {missing_total} MISSING" if missing_total else ""), kind


def _detection_files(folder: Path, sequence: int, image_only: bool) -> bool:
    """True when ``folder`` holds something for ``sequence`` in a layout its reader accepts."""
    if _lexists(folder / f"{sequence:04d}.txt"):
        return True
    if image_only:
        return False
    return (folder / f"{sequence:04d}").is_dir() or any(folder.glob(f"{sequence:02d}f[0-9][0-9][0-9][0-9].txt"))


def _check_detections(folder: Path, sequence: int, scenes: list[tuple[int, int | None]], cell: dict,
                      problems: _Problems) -> None:
    column = f"det: {folder.name}"
    image_only = "2d" in folder.name  # image-only boxes (e.g. rrc_2d_car): one csv per sequence
    if not _detection_files(folder, sequence, image_only):
        cell[column] = "-"
        if scenes:
            cell[column] = "MISSING"
            names = ", ".join(_scene_name(sequence, a, b) for a, b in scenes)
            problems.add(f"{folder}: no detections for scene {names} (expected {folder / f'{sequence:04d}.txt'}); "
                         "a run whose detector reads this folder stops there")
        return
    if image_only:
        found, error = _call(folder / f"{sequence:04d}.txt", read_2d_detections, folder / f"{sequence:04d}.txt")
    else:
        found, error = _call(folder, read_detections, folder, sequence)
    if error is not None:
        cell[column] = "MALFORMED"
        problems.add(error)
    else:
        cell[column] = f"{sum(1 for v in found.values() if len(v.score))} frames"


def _lidar_lines(root: KittiTrackingRoot, rows: list[dict], folders: dict[int, list[str]] | None, unswept: list[str],
                 lidar: str, problems: _Problems, notes: list[str]) -> None:
    """The lidar lines of the report: selected scenes without sweeps (a problem with ``real``), and which kind
    ``auto`` would use per sequence."""
    if unswept:
        velodyne = root.training / "velodyne"
        names = sorted({name.split(":")[0].zfill(4) for name in unswept})
        line = (f"{velodyne}: no NNNN sweep folder for scene{'s' if len(unswept) > 1 else ''} "
                f"{', '.join(unswept)}; " + _AUTO_FALLBACK.format(
                    what=f"sequence{'s' if len(names) > 1 else ''} {', '.join(names)}"))
        if lidar == "real":
            problems.add(line)
        else:
            notes.append(f"lidar: {line}")

    if folders is not None:
        kinds = {kind: [c["sequence"] for c in rows if c["lidar (auto)"] == kind]
                 for kind in ("real", "simulated/none")}
        notes.append("lidar: dataset.lidar=auto uses real sweeps for " + (", ".join(kinds["real"]) or "no scene")
                     + (f"; the SIMULATED stand-in (or none) for {', '.join(kinds['simulated/none'])}"
                        if kinds["simulated/none"] else ""))


def check_tree(root_path: str | Path, scenes: object = "paper", lidar: str = "auto") -> TreeReport:
    """Check every sequence's files, and that the tree holds what a run of ``scenes`` reads.

    Parameters
    ----------
    root_path
        The tree root (the folder holding ``training/``).
    scenes
        ``dataset.scenes`` of the run to check for (see :func:`framework.kitti.layout.resolve_scenes`);
        the paper's scenes by default.
    lidar
        ``dataset.lidar`` of the run. With ``real`` a selected scene without a sweep folder is a
        problem (the run refuses it); otherwise it is a note (``auto`` simulates it, or needs none).
        A sequence folder that exists but lacks sweeps of a selected scene is a problem either way:
        it looks like a broken download, and ``auto`` would quietly use the stand-in for it.

    Returns
    -------
    TreeReport
        One row per sequence that has a file or is selected, and every problem; never raises for a
        bad tree (a tree without ``training/label_02`` is one problem).
    """
    try:
        root = KittiTrackingRoot(root_path)
    except PersistBenchError as error:
        return TreeReport(pd.DataFrame({"sequence": []}), [str(error)])
    problems = _Problems()
    notes: list[str] = []
    result, error = _call(root.training / "label_02", check_scenes, scenes, root)
    selected, scene_problems = result if error is None else ([], [])
    if error is not None:
        problems.add(error)
    by_sequence: dict[int, list[tuple[int, int | None]]] = {}
    for sequence, first, end in selected:
        by_sequence.setdefault(sequence, []).append((first, end))
    notes.append(f"scenes: {len(selected)} selected ({scenes if isinstance(scenes, str) else 'custom'})"
                 + (": " + ", ".join(_scene_name(*s) for s in selected) if selected else ""))

    tree_problems = _Problems()
    detection_dirs: list[Path] = []
    if (root.root / "detections").is_dir():
        try:
            detection_dirs = sorted(p for p in (root.root / "detections").iterdir() if p.is_dir())
        except OSError as err:
            tree_problems.add(_message(err, root.root / "detections"))
    folders = _velodyne_folders(root, tree_problems, notes)
    unreadable: set[Path] = set()
    unswept: list[str] = []  # selected scenes whose sequence has no velodyne folder, while others have one
    rows = []
    for sequence in sorted(_tree_sequences(root, tree_problems) | set(by_sequence)):
        own = by_sequence.get(sequence, [])
        cell: dict = {"sequence": f"{sequence:04d}",
                      "scene": ", ".join(f"{a}-{'?' if b is None else b}" for a, b in own) or "-"}
        labels = _check_labels(root, sequence, own, cell, tree_problems, unreadable)
        needed = bool(own) or _lexists(root.label_path(sequence))
        _check_calib(root, sequence, own, needed, cell, tree_problems)
        _check_poses(root, sequence, own, labels, needed, cell, tree_problems)
        if folders is None:
            cell["velodyne"], cell["lidar (auto)"] = "-", "simulated/none" if own else "-"
        else:  # an empty folder is one problem line, not one per scene
            cell["velodyne"], cell["lidar (auto)"] = _check_velodyne(root, sequence, own, folders, tree_problems,
                                                                     report_gaps=bool(folders))
        if folders and own and sequence not in folders:
            unswept.extend(_scene_name(sequence, a, b) for a, b in own)
        for folder in detection_dirs:
            _check_detections(folder, sequence, own, cell, tree_problems)
        rows.append(cell)
    _lidar_lines(root, rows, folders, unswept, lidar, tree_problems, notes)
    for problem in scene_problems:  # a label file already reported unreadable says it better
        if not isinstance(problem, InputError) or problem.path not in unreadable:
            problems.add(str(problem))
    for line in tree_problems:
        problems.add(line)
    table = pd.DataFrame(rows).fillna("-") if rows else pd.DataFrame({"sequence": []})
    return TreeReport(table, list(problems), notes)


def format_report(report: TreeReport, root: str | Path) -> str:
    """The table, what the run would use, then one line per problem, then the verdict."""
    lines = [f"KITTI tree {root}", report.table.to_string(index=False), "", *report.notes]
    if report.errors:
        lines += ["", f"{len(report.errors)} problem(s):", *(f"  {e}" for e in report.errors), "", "check FAILED"]
    else:
        lines += ["", "check passed: every file present parses, and the selected scenes have every file they need"]
    return "\n".join(lines)
