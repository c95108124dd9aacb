"""``python run.py mode=check``: a user's KITTI tree validated with the runner's own parsers.

The check must agree with the run: whatever a run of the selected scenes would refuse (a repeated
ground-truth id, a label file that is a directory or a symlink loop, a missing label or poses file,
a velodyne folder without the scene's sweeps) is reported with its file, and every problem of the
tree is listed at once, never as a traceback.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from framework.config import REPO_ROOT
from framework.errors import InputError
from framework.kitti.labels import read_tracking_labels
from framework.kitti.layout import default_root
from framework.tree_check import TreeReport, check_tree, format_report


@pytest.fixture()
def tree(tmp_path: Path) -> Path:
    """A copy of three sequences of the embedded tree, with their detections."""
    src, dst = default_root(), tmp_path / "kitti"
    for folder in ("label_02", "calib", "poses"):
        (dst / "training" / folder).mkdir(parents=True)
        for seq in (0, 1, 2):
            shutil.copy(src / "training" / folder / f"{seq:04d}.txt", dst / "training" / folder)
    for name in ("pointrcnn", "rrc_2d_car"):
        (dst / "detections" / name).mkdir(parents=True)
        for seq in (0, 1, 2):
            shutil.copy(src / "detections" / name / f"{seq:04d}.txt", dst / "detections" / name)
    return dst


#: The three sequences of the small tree, as a scene list (sequence 1 with the paper's range).
THREE = [0, "1:181-447", 2]


def test_a_clean_tree_passes(tree: Path) -> None:
    report = check_tree(tree, THREE)
    assert report.ok, report.errors
    assert list(report.table["sequence"]) == ["0000", "0001", "0002"]
    assert report.table.loc[0, "labels"] == "154 frames"


def test_each_kind_of_problem_is_named_with_its_file(tree: Path) -> None:
    labels = tree / "training" / "label_02" / "0001.txt"
    lines = labels.read_text().splitlines()
    fields = lines[4].split(" ")
    fields[6] = "abc"  # the 2-D box's left edge
    lines[4] = " ".join(fields)
    labels.write_text("\n".join(lines) + "\n")
    (tree / "training" / "poses" / "0002.txt").write_text("1 0 0\n")
    (tree / "training" / "calib" / "0000.txt").unlink()
    velodyne = tree / "training" / "velodyne" / "0000"
    velodyne.mkdir(parents=True)
    np.zeros(8, np.float32).tofile(velodyne / "000000.bin")
    np.zeros(7, np.float32).tofile(velodyne / "000001.bin")  # 28 bytes: not whole points
    report = check_tree(tree, "all")
    text = "\n".join(report.errors)
    assert not report.ok
    assert "label_02/0001.txt:5:" in text  # the malformed label line, by file and line
    assert "poses/0002.txt:1: expected 12" in text
    assert "calib/0000.txt: calibration file not found" in text
    assert "000001.bin" in text and "28 bytes" in text
    assert report.table.loc[0, "velodyne"] == "2 sweeps, 1 MALFORMED, 152 MISSING"


def test_cli_prints_the_table_and_exits_1_on_a_problem(tree: Path) -> None:
    (tree / "detections" / "pointrcnn" / "0002.txt").write_text("not,a,detection\n")
    proc = subprocess.run([sys.executable, "run.py", "mode=check", f"dataset.root={tree}"], cwd=REPO_ROOT,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "det: pointrcnn" in proc.stdout and "check FAILED" in proc.stdout
    assert "pointrcnn/0002.txt" in proc.stdout


# --- the check agrees with the run --------------------------------------------------------------------


@pytest.fixture()
def paper_tree(tmp_path: Path) -> Path:
    """A copy of the embedded labels, calibration and poses (every sequence): the paper scenes pass."""
    src, dst = default_root() / "training", tmp_path / "kitti" / "training"
    for folder in ("label_02", "calib", "poses"):
        shutil.copytree(src / folder, dst / folder)
    return dst.parent


def _problems(report: TreeReport) -> str:
    return "\n".join(report.errors)


def test_the_embedded_tree_passes_for_the_paper_scenes(paper_tree: Path) -> None:
    report = check_tree(paper_tree)
    assert report.ok, report.errors
    assert list(report.table.loc[report.table["sequence"] == "0001", "scene"]) == ["181-447"]


def test_a_duplicated_label_line_is_named_by_file_and_line(paper_tree: Path) -> None:
    path = paper_tree / "training" / "label_02" / "0002.txt"
    lines = path.read_text().splitlines()
    lines.insert(40, lines[30])  # line 31 again, as line 41 (the same frame and track id)
    path.write_text("\n".join(lines) + "\n")
    frame, track = lines[30].split()[:2]
    expected = (f"{path}:41: expected each track id once per frame, got track id {track} again in frame {frame} "
                f"(first on line 31)")
    with pytest.raises(InputError) as raised:  # the run's parser, before any tracking
        read_tracking_labels(path)
    assert str(raised.value) == expected and raised.value.line == 41
    report = check_tree(paper_tree)
    assert report.errors == [expected]
    assert report.table.loc[2, "labels"] == "MALFORMED"


def test_dontcare_rows_may_share_id_minus_one(tmp_path: Path) -> None:
    dontcare = "0 -1 DontCare -1 -1 -10 1 2 3 4 -1000 -1000 -1000 -10 -1 -1 -10"
    car = "0 3 Car 0 0 0 1 2 3 4 1.5 1.6 4 1 1.7 10 0"
    path = tmp_path / "0000.txt"
    path.write_text("\n".join([dontcare, dontcare, car]) + "\n")
    assert list(read_tracking_labels(path)[0].track_id) == [-1, -1, 3]
    path.write_text("\n".join([car, dontcare, car.replace("0 3 Car", "1 3 Car"), car]) + "\n")
    with pytest.raises(InputError, match=r"0000\.txt:4: .*track id 3 again in frame 0 \(first on line 1\)"):
        read_tracking_labels(path)


def test_a_label_file_that_is_a_directory(paper_tree: Path) -> None:
    path = paper_tree / "training" / "label_02" / "0004.txt"
    path.unlink()
    path.mkdir()
    report = check_tree(paper_tree)
    assert report.errors == [f"{path}: expected a file, found a directory"]
    assert report.table.loc[4, "labels"] == "MALFORMED"


def test_a_label_file_in_a_symlink_loop(paper_tree: Path) -> None:
    path = paper_tree / "training" / "label_02" / "0005.txt"
    path.unlink()
    path.symlink_to(path.name)  # 0005.txt -> 0005.txt
    report = check_tree(paper_tree)
    assert report.errors == [f"{path}: cannot read file (Too many levels of symbolic links)"]


def test_a_missing_label_file_of_a_paper_scene(paper_tree: Path) -> None:
    path = paper_tree / "training" / "label_02" / "0003.txt"
    path.unlink()
    report = check_tree(paper_tree)
    assert report.errors == [f"{path}: label file not found; scene 3:0-144 needs it"]
    row = report.table.loc[report.table["sequence"] == "0003"].iloc[0]
    assert (row["scene"], row["labels"], row["calib"]) == ("0-144", "MISSING", "ok")
    assert check_tree(paper_tree, [0, 1, 2]).ok  # not selected: not needed


def test_every_file_a_selected_scene_needs_is_reported(paper_tree: Path) -> None:
    training = paper_tree / "training"
    for folder in ("label_02", "calib", "poses"):
        (training / folder / "0003.txt").unlink()
    report = check_tree(paper_tree)
    assert report.errors == [
        f"{training / 'label_02' / '0003.txt'}: label file not found; scene 3:0-144 needs it",
        f"{training / 'calib' / '0003.txt'}: calibration file not found; scene 3:0-144 needs it",
        f"{training}: no poses/0003.txt or oxts/0003.txt; scene 3:0-144 needs it",
    ]


def test_too_few_poses_for_a_scene(paper_tree: Path) -> None:
    path = paper_tree / "training" / "poses" / "0006.txt"
    path.write_text("".join(path.read_text().splitlines(keepends=True)[:200]))
    report = check_tree(paper_tree)
    assert report.errors == [f"{path}: 200 ego poses; scene 6:0-270 needs frames up to 269"]
    assert report.table.loc[6, "ego poses"] == "200 (poses) TOO FEW"


def test_a_scene_beyond_the_labels(paper_tree: Path) -> None:
    report = check_tree(paper_tree, ["0:0-200", 2])
    label = paper_tree / "training" / "label_02" / "0000.txt"
    assert report.errors == [f"{label}: scene '0:0-200': expected frames 0 <= first < end <= 154 (sequence 0000 has "
                             "154 frames), got 0-200"]


AUTO = ("dataset.lidar=auto uses the SIMULATED stand-in for {} (no lidar when neither detector nor tracker needs "
        "lidar), and dataset.lidar=real refuses the run")


def test_an_empty_velodyne_folder_is_reported(paper_tree: Path) -> None:
    velodyne = paper_tree / "training" / "velodyne"
    velodyne.mkdir()
    report = check_tree(paper_tree)
    assert report.errors == [f"{velodyne}: empty folder (no NNNN/NNNNNN.bin sweeps); " + AUTO.format("every scene")]
    assert set(report.table.loc[:9, "lidar (auto)"]) == {"simulated/none"}
    assert set(report.table.loc[10:, "lidar (auto)"]) == {"-"}  # not selected
    assert "lidar: dataset.lidar=auto uses real sweeps for no scene; the SIMULATED stand-in (or none) for 0000, " \
           "0001" in "\n".join(report.notes)


def test_no_velodyne_folder_is_no_problem(paper_tree: Path) -> None:
    report = check_tree(paper_tree)
    assert report.ok and set(report.table.loc[:9, "lidar (auto)"]) == {"simulated/none"}
    assert any("no " in note and "SIMULATED stand-in for every scene" in note for note in report.notes)


def test_velodyne_folders_must_hold_every_frame_of_a_scene(paper_tree: Path) -> None:
    """``auto`` takes real sweeps per sequence, only for a complete folder: a gap is reported per scene."""
    folder = paper_tree / "training" / "velodyne" / "0000"
    folder.mkdir(parents=True)
    sweep = np.zeros((10, 4), np.float32).tobytes()
    for frame in range(154):
        if frame != 7:
            (folder / f"{frame:06d}.bin").write_bytes(sweep)
    report = check_tree(paper_tree, [0, 2])
    velodyne = folder.parent
    missing_folder = f"{velodyne}: no NNNN sweep folder for scene 2:0-233; " + AUTO.format("sequence 0002")
    # a gap in a sequence's folder is a problem (a broken download); a sequence without a folder is a note
    # under dataset.lidar=auto (the embedded tree has sweeps for scene 0 only) and a problem under real
    assert report.errors == [f"{folder}: 153 of 154 sweeps (first missing or unusable: 000007.bin) for scene "
                             "0:0-154; " + AUTO.format("sequence 0000")]
    assert f"lidar: {missing_folder}" in report.notes
    assert missing_folder in check_tree(paper_tree, [0, 2], lidar="real").errors
    assert report.table.loc[0, "velodyne"] == "153 sweeps, 1 MISSING"
    assert list(report.table.loc[[0, 2], "lidar (auto)"]) == ["simulated/none", "simulated/none"]
    report = check_tree(paper_tree, [2, 3, "1:0-10"], lidar="real")  # every sequence without a folder: one line
    assert report.errors == [f"{velodyne}: no NNNN sweep folder for scenes 1:0-10, 2:0-233, 3:0-144; "
                             + AUTO.format("sequences 0001, 0002, 0003")]
    (folder / "000007.bin").write_bytes(sweep)
    report = check_tree(paper_tree, ["0:0-154"])
    assert report.ok, report.errors
    assert report.table.loc[0, "lidar (auto)"] == "real" and report.table.loc[0, "velodyne"] == "154 sweeps"


def test_a_broken_sweep_symlink_is_a_problem_line(paper_tree: Path) -> None:
    folder = paper_tree / "training" / "velodyne" / "0000"
    folder.mkdir(parents=True)
    sweep = np.zeros((10, 4), np.float32).tobytes()
    for frame in range(153):
        (folder / f"{frame:06d}.bin").write_bytes(sweep)
    broken = folder / "000004.bin"
    broken.unlink()
    broken.symlink_to("/nonexistent/000004.bin")
    report = check_tree(paper_tree, ["0:0-153"])
    assert report.errors == [
        f"{broken}: file not found (broken symbolic link to /nonexistent/000004.bin)",
        f"{folder}: 152 of 153 sweeps (first missing or unusable: 000004.bin) for scene 0:0-153; "
        + AUTO.format("sequence 0000"),
    ]
    assert report.table.loc[0, "velodyne"] == "153 sweeps, 1 MALFORMED"


def test_a_missing_poses_file_keeps_the_table_and_every_other_problem(paper_tree: Path) -> None:
    training = paper_tree / "training"
    (training / "poses" / "0001.txt").unlink()
    (training / "calib" / "0008.txt").write_text("P0: 1 2 3\n")
    labels = training / "label_02" / "0009.txt"
    labels.write_text(labels.read_text().replace(" Car ", " Kar ", 1))
    report = check_tree(paper_tree)
    text = format_report(report, paper_tree)
    assert len(report.table) == 21 and report.table.loc[1, "ego poses"] == "MISSING"
    assert report.table.loc[9, "calib"] == "ok" and report.table.loc[9, "labels"] == "MALFORMED"
    assert f"{training}: no poses/0001.txt or oxts/0001.txt; scene 1:181-447 needs it" in report.errors
    assert any(e.startswith(f"{training / 'calib' / '0008.txt'}") for e in report.errors)
    assert any(e.startswith(f"{labels}:") and "Kar" in e for e in report.errors)
    assert len(report.errors) == 3, report.errors
    assert "sequence" in text and "0020" in text and "3 problem(s):" in text and text.endswith("check FAILED")


def test_an_oversized_label_file_is_refused_without_reading_it(paper_tree: Path) -> None:
    path = paper_tree / "training" / "label_02" / "0007.txt"
    with path.open("r+b") as handle:
        handle.truncate(300 * 2**20)  # sparse: no disk, no memory
    start = time.perf_counter()
    report = check_tree(paper_tree)
    assert time.perf_counter() - start < 10
    assert report.errors == [f"{path}: file is 300 MB; text inputs are limited to 200 MB (expected a KITTI text file; "
                             "the largest, label_02/0019.txt, is 1.5 MB)"]


def test_an_unreadable_label_file_is_a_problem_line(paper_tree: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = paper_tree / "training" / "label_02" / "0002.txt"
    real_open = Path.open

    def no_permission(self: Path, *args: object, **kwargs: object) -> object:
        if self == path:  # chmod 0 does not stop root, who runs these tests in containers
            raise PermissionError(13, "Permission denied", str(self))
        return real_open(self, *args, **kwargs)

    monkeypatch.setattr(Path, "open", no_permission)
    assert check_tree(paper_tree).errors == [f"{path}: cannot read file (Permission denied)"]


def test_a_malformed_scene_list_is_one_problem(paper_tree: Path) -> None:
    report = check_tree(paper_tree, ["0:5-1", "x", 2])
    assert len(report.errors) == 2, report.errors
    assert "'0:5-1': expected frames 0 <= first < end" in report.errors[0]
    assert report.errors[1].startswith("dataset.scenes: scene 'x': expected")


def test_cli_checks_the_paper_scenes_and_lists_every_problem(paper_tree: Path) -> None:
    training = paper_tree / "training"
    (training / "label_02" / "0003.txt").unlink()
    (training / "poses" / "0005.txt").unlink()
    (training / "velodyne").mkdir()
    labels = training / "label_02" / "0002.txt"
    lines = labels.read_text().splitlines()
    labels.write_text("\n".join([*lines[:13], lines[12], *lines[13:]]) + "\n")  # line 13 (a Car) again
    proc = subprocess.run([sys.executable, "run.py", "mode=check", f"dataset.root={paper_tree}"], cwd=REPO_ROOT,
                          capture_output=True, text=True, timeout=120)
    out = proc.stdout
    assert proc.returncode == 1, out + proc.stderr
    assert "Traceback" not in out + proc.stderr
    assert f"{training / 'label_02' / '0003.txt'}: label file not found; scene 3:0-144 needs it" in out
    assert f"{training}: no poses/0005.txt or oxts/0005.txt; scene 5:0-296 needs it" in out
    assert f"{labels}:14: expected each track id once per frame, got track id 10 again in frame 2 (first on line 13)" \
        in out
    assert f"{training / 'velodyne'}: empty folder" in out
    assert "4 problem(s):" in out and "check FAILED" in out
    # dataset.scenes reaches the check: sequence 3 is no longer needed (sequence 5 still has labels, so its
    # missing poses remain a problem of the tree)
    proc = subprocess.run([sys.executable, "run.py", "mode=check", f"dataset.root={paper_tree}",
                           "dataset.scenes=[0,2]"], cwd=REPO_ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1 and "3 problem(s):" in proc.stdout, proc.stdout + proc.stderr
    assert "0003.txt" not in proc.stdout and "scenes: 2 selected (custom): 0:0-154, 2:0-233" in proc.stdout
