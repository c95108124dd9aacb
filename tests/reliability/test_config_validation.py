"""Validated configuration (issue 13): a value that cannot work stops the run before any work, in one line.

Each case below used to be stored as a valid result with exit status 0 (``tracker.survival=nan`` gave
MOTA 1.0, ``gate_sigma=-1`` acted as +1, an all-zero P2 gave MOTA 0.0 and passed ``mode=check``,
``false_survival: true`` in a fitted.yaml was read as 1.0, ``hypotheses=100000`` ran out of memory).
"""

from __future__ import annotations

import dataclasses
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from framework.config import REPO_ROOT
from framework.errors import ConfigError, InputError
from framework.evaluation.prepare import EvalParams
from framework.kitti.calib import read_calibration
from framework.kitti.layout import default_root
from framework.plugins import build_registry
from framework.validation import (
    METADATA_KEY,
    Kind,
    Range,
    describe_range,
    param,
    path_keys,
    rules,
    validate_params,
    validate_plugin_config,
    validate_values,
)
from plugins.trackers.pdfmht.params import PDFMHTParams
from plugins.trackers.pdfmht.tracker import apply_calibration

REGISTRY = build_registry()
NAN = float("nan")


def _build(kind: str, name: str, **values: Any) -> Any:
    return REGISTRY.get(kind, name).build(values)


# ------------------------------------------------------------------------------- the reported situations
#: (kind, plugin, key, value, the message) for every plugin value listed in the issue.
PLUGIN_CASES = [
    ("tracker", "pdfmht", "survival", NAN, "tracker.survival=nan: expected a finite number in (0, 1]"),
    ("tracker", "pdfmht", "gate_sigma", NAN, "tracker.gate_sigma=nan: expected a finite number > 0"),
    ("tracker", "pdfmht", "gate_sigma", -1.0, "tracker.gate_sigma=-1.0: expected a finite number > 0"),
    ("tracker", "pdfmht", "dt", 0.0, "tracker.dt=0.0: expected a finite number > 0"),
    ("tracker", "pdfmht", "hypotheses", 100000, "tracker.hypotheses=100000: expected an integer in [1, 1000]"),
    ("detector", "pointrcnn", "min_probability", NAN,
     "detector.min_probability=nan: expected a finite number in [0, 1)"),
]


@pytest.mark.parametrize("kind, name, key, value, message", PLUGIN_CASES, ids=[f"{c[2]}={c[3]}" for c in PLUGIN_CASES])
def test_reported_plugin_values_stop_the_build_naming_key_value_and_range(kind: str, name: str, key: str, value: Any,
                                                                          message: str) -> None:
    with pytest.raises(ConfigError) as info:
        _build(kind, name, **{key: value})
    assert str(info.value) == message
    # run.py's early check gives the same line, before any plugin is built
    with pytest.raises(ConfigError, match=re.escape(message)):
        validate_plugin_config(REGISTRY.get(kind, name), {"name": name, key: value}, kind)


@pytest.mark.parametrize("key, value, message", [
    ("prediction_frames", -5, "eval.prediction_frames=-5: expected an integer in [1, 1000]"),
    ("iou_threshold", NAN, "eval.iou_threshold=nan: expected a finite number in (0, 1]"),
    ("iou_threshold", 2.0, "eval.iou_threshold=2.0: expected a finite number in (0, 1]"),
])
def test_reported_eval_values_stop_eval_params(key: str, value: Any, message: str) -> None:
    with pytest.raises(ConfigError) as info:
        EvalParams(**{key: value})
    assert str(info.value) == message


def test_all_zero_p2_is_rejected_with_file_and_line(tmp_path: Path) -> None:
    path = tmp_path / "0000.txt"
    shutil.copy(default_root() / "training" / "calib" / "0000.txt", path)
    lines = path.read_text().splitlines()
    assert lines[2].startswith("P2:")
    lines[2] = "P2: " + " ".join(["0.000000000000e+00"] * 12)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError) as info:
        read_calibration(path)
    assert str(info.value) == (f"{path}:3: expected a camera projection (left 3x3 block invertible) after P2; "
                               "got all zeros")
    assert info.value.line == 3


@pytest.mark.parametrize("line, edit, message", [
    # a projection whose left 3×3 is singular (third row 0 0 0) but not all zeros
    (2, lambda c: [*c[:8], "0", "0", "0", *c[11:]], "after P2; got a singular left 3x3 block"),
    (4, lambda c: ["0"] * 9, "expected an invertible rotation after R0_rect; got all zeros"),
    (4, lambda c: [*c[:3], *c[:3], *c[6:]], "after R0_rect; got a singular 3x3 matrix"),  # two equal rows
    (5, lambda c: ["0"] * 3 + c[3:], "after Tr_velo_to_cam; got a singular rotation block"),
    (6, lambda c: ["1e-300"] * 12, "after Tr_imu_to_velo; got a singular rotation block"),  # tiny but degenerate
])
def test_degenerate_calibration_matrices_name_file_and_line(tmp_path: Path, line: int, edit: Any, message: str) -> None:
    path = tmp_path / "0000.txt"
    shutil.copy(default_root() / "training" / "calib" / "0000.txt", path)
    lines = path.read_text().splitlines()
    key, cells = lines[line].split()[0], lines[line].split()[1:]
    lines[line] = " ".join([key, *edit(cells)])
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=message) as info:
        read_calibration(path)
    assert str(info.value).startswith(f"{path}:{line + 1}: expected ")


def test_tracking_spelling_is_named_in_the_calibration_message(tmp_path: Path) -> None:
    path = tmp_path / "0000.txt"
    shutil.copy(default_root() / "training" / "calib" / "0000.txt", path)
    lines = path.read_text().splitlines()
    lines[4] = "R_rect " + " ".join(["0"] * 9)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r":5: expected an invertible rotation after R_rect; got all zeros"):
        read_calibration(path)


def test_mode_check_reports_an_all_zero_p2(tmp_path: Path) -> None:
    from framework.tree_check import check_tree

    src, root = default_root(), tmp_path / "kitti"
    for folder in ("label_02", "calib", "poses"):
        (root / "training" / folder).mkdir(parents=True)
        shutil.copy(src / "training" / folder / "0000.txt", root / "training" / folder)
    calib = root / "training" / "calib" / "0000.txt"
    lines = calib.read_text().splitlines()
    lines[2] = "P2: " + " ".join(["0"] * 12)
    calib.write_text("\n".join(lines) + "\n")
    report = check_tree(root, [0])
    assert not report.ok
    assert any(f"{calib}:3: expected a camera projection" in error for error in report.errors), report.errors


@pytest.mark.parametrize("text, shown", [
    ("false_survival: true\n", "got True (a boolean)"),
    ("false_survival: .nan\n", "got nan"),
    ("false_survival: .inf\n", "got inf"),
    ("false_survival: '0.5'\n", "got '0.5' (a string)"),
    ("false_survival:\n", "got None (empty)"),
    ("detectability_steady_state: 0.9\ndetectability_timestep_ratio: 0\n", "got 0"),
])
def test_calibration_file_values_are_numbers_in_range(tmp_path: Path, text: str, shown: str) -> None:
    path = tmp_path / "fitted.yaml"
    path.write_text("# fitted by mode=persistence\n" + text)
    with pytest.raises(InputError) as info:
        apply_calibration(PDFMHTParams(), path)
    message = str(info.value)
    key = text.strip().splitlines()[-1].split(":")[0]
    line = len(text.strip().splitlines()) + 1  # after the comment line
    assert message == f"{path}:{line}: {key} must be a number in (0, 1], {shown}"


def test_calibration_true_is_refused_by_the_tracker_build(tmp_path: Path) -> None:
    path = tmp_path / "fitted.yaml"
    path.write_text("false_survival: true\n")
    with pytest.raises(InputError, match=r"fitted\.yaml:1: false_survival must be a number in \(0, 1\], got True"):
        _build("tracker", "pdfmht", calibration=str(path))


# ------------------------------------------------------------------------------- every key declares a range
def _params_types() -> list[tuple[str, type]]:
    out = [("eval", EvalParams)]
    for kind, table in (("detector", REGISTRY.detectors), ("tracker", REGISTRY.trackers)):
        out += [(f"{kind} {name}", spec.params) for name, spec in sorted(table.items())]
    return out


@pytest.mark.parametrize("label, params", _params_types(), ids=[label for label, _ in _params_types()])
def test_every_field_declares_a_range_and_its_default_passes(label: str, params: type) -> None:
    fields = dataclasses.fields(params)
    undeclared = [f.name for f in fields if METADATA_KEY not in f.metadata]
    assert not undeclared, f"{label}: no declared range for {undeclared}"
    declared = rules(params)
    assert set(declared) == {f.name for f in fields}
    for name, rule in declared.items():
        assert rule.kind.base != "any", f"{label}.{name}: annotation gives no value kind"
        assert describe_range(rule)
    validate_params(params(), label.split()[0])


def test_defaults_are_the_same_values_as_before() -> None:
    """Spot checks that moving to param() kept every default (results must stay bit-identical)."""
    p = PDFMHTParams()
    assert (p.survival, p.gate_sigma, p.dt, p.hypotheses, p.visibility) == (0.997, 4.0, 0.1, 1, "constant")
    assert p.process_noise == [0.4, 0.4, 0.1, 0.2, 0.15, 1.7, 0.3] and isinstance(p.process_noise, list)
    assert PDFMHTParams().process_noise is not p.process_noise  # still a fresh list per instance
    assert EvalParams().scored_classes == ("Car",)
    assert REGISTRY.detectors["fusion"].params().camera_params == {}


def test_hydra_schema_keeps_defaults() -> None:
    from framework.config import _schema_of

    schema = _schema_of(PDFMHTParams, "pdfmht")
    values = dataclasses.asdict(schema())
    assert values["name"] == "pdfmht"
    assert {k: v for k, v in values.items() if k != "name"} == dataclasses.asdict(PDFMHTParams())
    assert dataclasses.asdict(_schema_of(EvalParams)())["scored_classes"] == ["Car"]


def test_path_keys() -> None:
    expected = {"pointrcnn": ["path"], "voxeljones": ["model"], "mono3d": ["path", "label_path"], "monogrnet": ["path"],
                "fusion": ["camera_params.path"], "sparse_lidar": []}
    for name, keys in expected.items():
        assert path_keys(REGISTRY.detectors[name].params) == keys, name
    assert path_keys(PDFMHTParams) == ["calibration"]
    assert path_keys(REGISTRY.trackers["ab3dmot"].params) == []


# ------------------------------------------------------------------------------- kinds and messages
@dataclasses.dataclass
class _Example:
    ratio: float = param(0.5, gt=0, le=1)
    count: int = param(3, ge=1, le=10)
    flag: bool = param(True)
    mode: str = param("a", choices=("a", "b"))
    where: str = param("", path=True)
    sizes: list[float] = param([1.0, 2.0], gt=0, length=2)
    names: tuple[str, ...] = param(("x",), min_length=1)
    maybe: float | None = param(None, ge=0)
    table: dict[str, Any] = param({})
    loose: float = param(1.0, finite=False)


@pytest.mark.parametrize("key, value, message", [
    ("ratio", True, "x.ratio=true: expected a finite number in (0, 1]"),  # a boolean is not a number
    ("ratio", "0.5", "x.ratio='0.5'"),
    ("ratio", math.inf, "x.ratio=inf: expected a finite number in (0, 1]"),
    ("count", True, "x.count=true: expected an integer in [1, 10]"),
    ("count", 2.0, "x.count=2.0: expected an integer in [1, 10]"),
    ("count", 11, "x.count=11: expected an integer in [1, 10]"),
    ("flag", 1, "x.flag=1: expected true or false"),
    ("flag", 0.0, "x.flag=0.0: expected true or false"),
    ("mode", "c", "x.mode=c: unknown mode 'c'; expected one of a, b"),
    ("mode", 1, "x.mode=1: expected one of a, b"),
    ("where", 3, "x.where=3: expected a file or folder path"),
    ("sizes", [1.0], "x.sizes=[1.0]: expected a list of 2 finite numbers > 0 (got 1 item)"),
    ("sizes", [1.0, True], "x.sizes=[1.0, true]: expected a list of 2 finite numbers > 0 (item 1 is true)"),
    ("sizes", "12", "x.sizes='12': expected a list of 2 finite numbers > 0"),
    ("names", [], "x.names=[]: expected a non-empty list of strings (got 0 items)"),
    ("maybe", -1.0, "x.maybe=-1.0: expected a finite number >= 0 or null"),
    ("sizes", None, "x.sizes=null: expected a list of 2 finite numbers > 0"),
    ("table", [1], "x.table=[1]: expected a mapping"),
    ("loose", NAN, "x.loose=nan: expected a number"),
])
def test_violations_read_key_value_and_range(key: str, value: Any, message: str) -> None:
    with pytest.raises(ConfigError) as info:
        validate_values(_Example, {key: value}, "x")
    assert str(info.value).startswith(message)
    assert "\n" not in str(info.value)


def test_valid_values_of_every_kind_pass() -> None:
    import numpy as np

    validate_values(_Example, {"ratio": 1, "count": np.int64(10), "flag": np.bool_(False), "mode": "b",
                               "where": "/tmp/x", "sizes": (0.1, np.float32(2)), "names": ["y", "z"], "maybe": None,
                               "table": {"a": 1}, "loose": math.inf, "unknown_key": NAN, "name": "x"}, "x")


def test_describe_range_forms() -> None:
    assert describe_range(Range(gt=0, le=1)) == "a finite number in (0, 1]"
    assert describe_range(Range(ge=1, le=1000), Kind("int")) == "an integer in [1, 1000]"
    assert describe_range(Range(choices=("tracks", "constant", "lidar")), Kind("str")) == \
        "one of tracks, constant, lidar"
    assert describe_range(Range(gt=0, length=7), Kind("float", sequence=True)) == "a list of 7 finite numbers > 0"
    assert describe_range(Range(lt=0.5), Kind("float", optional=True)) == "a finite number < 0.5 or null"
    with pytest.raises(TypeError):
        Range(gt=0, ge=0)


def test_nested_camera_keys_of_fusion_are_named_in_full() -> None:
    with pytest.raises(ConfigError, match=r"^detector\.camera_params\.ground=stereo: unknown ground 'stereo'"):
        _build("detector", "fusion", camera_params={"ground": "stereo"})
    with pytest.raises(ConfigError, match=r"^detector\.lidar_params\.rings=\[99\]: expected a non-empty list"):
        _build("detector", "fusion", lidar_params={"rings": [99]})


def test_ab3dmot_preset_fields_may_stay_null() -> None:
    tracker = _build("tracker", "ab3dmot", preset="2022", threshold=None, min_hits=None)
    assert tracker.settings.threshold == -0.2
    with pytest.raises(ConfigError, match=r"^tracker\.min_hits=-1: expected an integer in \[0, 1000\] or null$"):
        _build("tracker", "ab3dmot", min_hits=-1)


# ------------------------------------------------------------------------------- end to end
def _cli(tmp_path: Path, *overrides: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "run.py", *overrides, "progress=false", f"results_dir={tmp_path}"],
                          cwd=REPO_ROOT, capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("override, message", [
    ("tracker.survival=nan", "error: tracker.survival=nan: expected a finite number in (0, 1]"),
    ("eval.prediction_frames=-5", "error: eval.prediction_frames=-5: expected an integer in [1, 1000]"),
])
def test_cli_stops_with_one_line_and_exit_2(tmp_path: Path, override: str, message: str) -> None:
    result = _cli(tmp_path, override)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert lines == [message], result.stderr
    assert not list(tmp_path.rglob("metrics.json"))
