"""The issue's "done when", through the public entry points: copy the embedded data, corrupt ONE line of ONE
real file, and the command line answers with one line naming that file and line (and what was expected).

Each case is a ``python run.py ...`` (or ``python -m framework.evaluation``) subprocess; a fixture starts its
commands at once so their ~3 s start-ups overlap on the two cores. One ``mode=check`` run covers the tracking-tree
parsers together (labels, calibration, poses, raw OXTS, AB3DMOT csv, RRC 2-D csv: one problem line each); the
others stop at their first error, as a run does; a copy of ``conf/`` with one corrupted YAML value covers the
configuration. To keep the default suite fast, the VoxelJones model and the KITTI object tree (velodyne,
label_2) are checked in-process there (the functions those commands call) and through the command line in the
slow suite.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
from fuzz_support import KITTI, KITTI_OBJECT, REPO
from test_fuzz_detections import CSV, _object_line
from test_fuzz_poses import _oxts_lines
from test_fuzz_tables import WRITTEN

from framework.errors import PersistBenchError
from framework.evaluation.prepare import EvalParams
from framework.plugins import build_registry


def _corrupt(path: Path, line: int, edit) -> None:
    """Replace line ``line`` (1-based) of ``path`` by ``edit(cells)`` (cells split like the format)."""
    lines = path.read_text().splitlines()
    separator = "," if "," in lines[line - 1] else None
    cells = lines[line - 1].split(separator)
    lines[line - 1] = (separator or " ").join(edit(cells))
    path.write_text("\n".join(lines) + "\n")


def _set(cells: list[str], **values: str) -> list[str]:
    for index, value in values.items():
        cells[int(index.removeprefix("c"))] = value
    return cells


def _tracking_tree(root: Path) -> None:
    """Sequences 0000 (every file) and 0003 (raw OXTS instead of poses), one line corrupted in each file."""
    for sub in ("training/label_02", "training/calib", "training/poses", "detections/pointrcnn",
                "detections/rrc_2d_car"):
        (root / sub).mkdir(parents=True)
        shutil.copy(KITTI / sub / "0000.txt", root / sub / "0000.txt")
    for sub in ("training/label_02", "training/calib", "detections/pointrcnn", "detections/rrc_2d_car"):
        shutil.copy(KITTI / sub / "0003.txt", root / sub / "0003.txt")
    (root / "training" / "oxts").mkdir()
    (root / "training" / "oxts" / "0003.txt").write_text("\n".join(_oxts_lines(3)) + "\n")
    t = root / "training"
    # Non-ASCII digits, which Python's float reads and NumPy's parser does not (used to lose the line number).
    _corrupt(t / "label_02" / "0000.txt", 12, lambda c: _set(c, c6="٢٩٦.٧"))
    _corrupt(t / "calib" / "0000.txt", 3, lambda c: _set(c, c4="nan"))
    # A huge rotation entry (used to leak NumPy overflow warnings before the rigidity error).
    _corrupt(t / "poses" / "0000.txt", 40, lambda c: _set(c, c0="1.7e308"))
    # A longitude of 1e308 (used to give NaN poses without any error).
    _corrupt(t / "oxts" / "0003.txt", 20, lambda c: _set(c, c1="1e308"))
    # h = 1.7e308, y = -1.7e308: each finite, the box's centre height overflows (used to be a file-less error).
    _corrupt(root / "detections" / "pointrcnn" / "0000.txt", 5, lambda c: _set(c, c7="1.7e308", c11="-1.7e308"))
    _corrupt(root / "detections" / "rrc_2d_car" / "0000.txt", 9, lambda c: [c[0], c[3], c[2], c[1], c[4], c[5]])


def _monogrnet_folder(root: Path) -> Path:
    """MonoGRNet-style per-frame files (PointRCNN's detections of sequence 0000 in object form), one corrupted."""
    folder = root / "monogrnet"
    rows = [line for line in CSV[0] if int(line.split(",")[0]) < 6]
    for frame in range(6):
        path = folder / "0000" / f"{frame:06d}.txt"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("\n".join(_object_line(r) for r in rows if int(r.split(",")[0]) == frame) + "\n")
    _corrupt(folder / "0000" / "000003.txt", 2, lambda c: c[:9])
    return folder


def _object_tree(root: Path, broken: str) -> Path:
    """A copy of the KITTI object frames with velodyne 000000.bin cut by 3 bytes, or label_2 line 1 broken."""
    shutil.copytree(KITTI_OBJECT, root)
    if broken == "velodyne":
        path = root / "training" / "velodyne" / "000000.bin"
        path.write_bytes(path.read_bytes()[:-3])
    else:
        _corrupt(root / "training" / "label_2" / "000000.txt", 1, lambda c: _set(c, c8="-1.89"))
    return root


def _model(root: Path) -> Path:
    with np.load(REPO / "data" / "voxeljones" / "BT630.npz") as model:
        arrays = {k: model[k] for k in model.files}
    arrays["splits"] = arrays["splits"].copy()
    arrays["splits"][4, 2, 3] = 49  # u_hi of tree 4 node 2 beyond the 48-voxel anchor box
    np.savez(root / "broken_bt630.npz", **arrays)
    return root / "broken_bt630.npz"


def _conf_copy(root: Path, replacement: str) -> Path:
    """A copy of ``conf/`` whose ``tracker/pdfmht.yaml`` ends with the line ``replacement``.

    The option YAML holds only what differs from the schema (``tests/cli/test_option_yamls.py``), so a
    broken value is added as a new last line rather than written over an existing one.
    """
    conf = root / "conf"
    shutil.copytree(REPO / "conf", conf)
    path = conf / "tracker" / "pdfmht.yaml"
    path.write_text(path.read_text().rstrip("\n") + "\n" + replacement + "\n")
    return conf


def _run_dir(root: Path) -> Path:
    """A finished-run folder for ``python -m framework.evaluation``: estimates written by the runner's writer."""
    run = root / "run"
    (run / "estimates").mkdir(parents=True)
    (run / "predictions").mkdir()
    (run / "estimates" / "0000.txt").write_text("\n".join(WRITTEN) + "\n")
    (run / "predictions" / "0000.txt").write_text("")
    _corrupt(run / "estimates" / "0000.txt", 7, lambda c: _set(c, c0="3.5"))
    eval_values = {**asdict(EvalParams()), "scored_classes": list(EvalParams().scored_classes)}
    (run / "metrics.json").write_text(json.dumps({"scenes": [[0, 0, 60]], "config": {
        "eval": eval_values, "dataset_root": str(KITTI)}}))
    return run


def _start(root: Path, commands: dict[str, list[str]]) -> dict:
    env = {**os.environ, "MPLBACKEND": "Agg", "HYDRA_FULL_ERROR": "0"}
    procs: dict = {name: subprocess.Popen(command, cwd=root, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                          text=True) for name, command in commands.items()}
    procs["root"] = root
    return procs


def _stop(procs: dict) -> None:
    for proc in procs.values():
        if isinstance(proc, subprocess.Popen) and proc.poll() is None:
            proc.kill()
            proc.communicate()


RUN = [sys.executable, str(REPO / "run.py")]


@pytest.fixture(scope="module")
def cli(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """The default suite's commands (~7 s of CPU on two cores), started at once; each test waits for its own."""
    root = tmp_path_factory.mktemp("cli")
    _tracking_tree(root / "kitti")
    common = ["progress=false", f"results_dir={root / 'results'}"]
    procs = _start(root, {
        # The scenes of the tree (the default, the paper's scenes, would also report the missing sequences).
        "check": [*RUN, "mode=check", f"dataset.root={root / 'kitti'}", "dataset.scenes=[0,3]", *common,
                  f"hydra.run.dir={root / 'h1'}"],
        "monogrnet": [*RUN, "detector=monogrnet", f"detector.path={_monogrnet_folder(root)}", "tracker=none",
                      "dataset.scenes=['0:0-6']", *common, f"hydra.run.dir={root / 'h2'}"],
        "evaluation": [sys.executable, "-m", "framework.evaluation", str(_run_dir(root))],
        "config": [*RUN, "--config-path", str(_conf_copy(root / "c1", "gate_sigma: abc   # corrupted")),
                   *common, f"hydra.run.dir={root / 'h3'}"],
    })
    yield procs
    _stop(procs)


@pytest.fixture(scope="module")
def cli_slow(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """The slow suite's commands: the VoxelJones model, the object tree (velodyne, label_2), bad config input."""
    root = tmp_path_factory.mktemp("cli_slow")
    common = ["progress=false", f"results_dir={root / 'results'}"]
    procs = _start(root, {
        "voxeljones": [*RUN, "detector=voxeljones", f"detector.model={_model(root)}", "tracker=none",
                       "dataset.scenes=['0:0-6']", *common, f"hydra.run.dir={root / 'h3'}"],
        "velodyne": [*RUN, "mode=lidar_check", f"lidar_check.object_root={_object_tree(root / 'o1', 'velodyne')}",
                     f"lidar_check.out_dir={root / 'lidar1'}", *common, f"hydra.run.dir={root / 'h4'}"],
        "label_2": [*RUN, "mode=lidar_check", f"lidar_check.object_root={_object_tree(root / 'o2', 'label')}",
                    f"lidar_check.out_dir={root / 'lidar2'}", *common, f"hydra.run.dir={root / 'h5'}"],
        "override": [*RUN, "tracker.gate_sigma=abc", *common, f"hydra.run.dir={root / 'h6'}"],
        "yaml": [*RUN, "--config-path", str(_conf_copy(root / "c2", "gate_sigma: [4.0   # corrupted")),
                 *common, f"hydra.run.dir={root / 'h7'}"],
    })
    yield procs
    _stop(procs)


def _finish(cli: dict, name: str) -> tuple[int, list[str], list[str]]:
    out, err = cli[name].communicate(timeout=300)
    lines = lambda text: [line for line in text.splitlines() if line.strip()]  # noqa: E731
    return cli[name].returncode, lines(out), lines(err)


def _one_line_error(cli: dict, name: str) -> str:
    code, out, err = _finish(cli, name)
    assert code == 2, (code, out, err)
    assert len(err) == 1, err
    return err[0]


@pytest.mark.parametrize(("relative", "line", "expected"), [
    ("training/label_02/0000.txt", 12, "expected a number in column 7 (x1), got '٢٩٦.٧'"),
    ("training/calib/0000.txt", 3, "expected 12 finite numbers after P2"),
    ("training/poses/0000.txt", 40, "expected a rigid transform"),
    ("training/oxts/0003.txt", 20, "expected a longitude in [-180, 180] degrees"),
    ("detections/pointrcnn/0000.txt", 5, "centre height y - h/2 is a finite number"),
    ("detections/rrc_2d_car/0000.txt", 9, "expected an image box with x2 >= x1"),
])
def test_check_names_each_corrupted_file_and_line(cli: dict, relative: str, line: int, expected: str) -> None:
    """``run.py mode=check``: every corrupted file is one problem line ``<file>:<line>: expected ...``."""
    code, out, err = _finish(cli, "check") if "check_result" not in cli else cli["check_result"]
    cli["check_result"] = (code, out, err)
    assert code == 1 and not err, (code, err)
    problems = [text.strip() for text in out if text.startswith("  /")]
    target = f"{cli['root'] / 'kitti' / relative}:{line}: "
    hits = [p for p in problems if p.startswith(target)]
    assert len(hits) == 1 and expected in hits[0], problems
    assert len(problems) == 6, problems  # one per corrupted file, nothing else


def test_run_monogrnet_frame_file_names_file_and_line(cli: dict) -> None:
    line = _one_line_error(cli, "monogrnet")
    assert f"{cli['root'] / 'monogrnet' / '0000' / '000003.txt'}:2: expected 16 space-separated columns" in line


def test_rescoring_names_the_estimate_file_and_line(cli: dict) -> None:
    line = _one_line_error(cli, "evaluation")
    path = cli["root"] / "run" / "estimates" / "0000.txt"
    assert f"{path}:7: expected an integer in 0..99999 in column 1 (frame), got '3.5'" in line


# --- the same corruptions in-process (default suite), and through the command line (slow suite) ---------

def _voxeljones_message(path: Path) -> str:
    return f"{path}: split box of tree 4 node 2 is"


def _velodyne_message(root: Path) -> str:
    path = root / "training" / "velodyne" / "000000.bin"
    return f"{path}: expected a non-empty float32 N×4 point file (size a multiple of 16 bytes), got " \
           f"{path.stat().st_size} bytes"


def _label_2_message(root: Path) -> str:
    return f"{root / 'training' / 'label_2' / '000000.txt'}:1: expected non-negative box sizes h, w, l"


def test_voxeljones_model_error_names_file(tmp_path: Path) -> None:
    """What ``run.py detector=voxeljones detector.model=<file>`` does first: build the detector."""
    path = _model(tmp_path)
    with pytest.raises(PersistBenchError) as info:
        build_registry().get("detector", "voxeljones").build({"model": str(path)})
    assert str(info.value).startswith(_voxeljones_message(path)) and len(str(info.value).splitlines()) == 1


@pytest.mark.parametrize("broken", ["velodyne", "label"])
def test_lidar_check_error_names_file(tmp_path: Path, broken: str) -> None:
    """What ``run.py mode=lidar_check`` does: the real sweep of frame 0, then its labels."""
    from framework.lidar.validation import lidar_check

    root = _object_tree(tmp_path / "object", broken)
    with pytest.raises(PersistBenchError) as info:
        lidar_check(root, tmp_path / "out")
    expected = _velodyne_message(root) if broken == "velodyne" else _label_2_message(root)
    assert str(info.value).startswith(expected) and len(str(info.value).splitlines()) == 1


@pytest.mark.slow
def test_run_voxeljones_model_names_file(cli_slow: dict) -> None:
    expected = _voxeljones_message(cli_slow["root"] / "broken_bt630.npz")
    assert _one_line_error(cli_slow, "voxeljones").startswith(f"error: {expected}")


@pytest.mark.slow
def test_run_lidar_check_velodyne_names_file_and_size(cli_slow: dict) -> None:
    assert _one_line_error(cli_slow, "velodyne") == f"error: {_velodyne_message(cli_slow['root'] / 'o1')}"


@pytest.mark.slow
def test_run_lidar_check_object_label_names_file_and_line(cli_slow: dict) -> None:
    assert _one_line_error(cli_slow, "label_2").startswith(f"error: {_label_2_message(cli_slow['root'] / 'o2')}")


def test_run_bad_config_value_in_a_yaml_file_is_one_line(cli: dict) -> None:
    """A copy of conf/ with ``gate_sigma: abc`` in tracker/pdfmht.yaml: one line naming the config and the key
    (Hydra's validation error carries the config's name, not its line)."""
    line = _one_line_error(cli, "config")
    assert line.startswith("error: config: In 'tracker/pdfmht'") and "tracker.gate_sigma" in line and "'abc'" in line


@pytest.mark.slow
def test_run_bad_config_override_is_one_line(cli_slow: dict) -> None:
    line = _one_line_error(cli_slow, "override")
    assert line.startswith("error: config: ") and "tracker.gate_sigma" in line and "abc" in line


@pytest.mark.slow
def test_run_yaml_syntax_error_is_one_line(cli_slow: dict) -> None:
    line = _one_line_error(cli_slow, "yaml")
    assert "tracker/pdfmht.yaml" in line and "line " in line
