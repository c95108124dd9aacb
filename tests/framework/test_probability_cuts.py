"""Probability cutoffs after the detection cache: a declared cutoff must be exactly a cut of the floor detections."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from framework.config import REPO_ROOT
from framework.kitti.layout import KittiTrackingRoot, default_root
from framework.kitti.lidar import read_velodyne
from framework.plugins import build_registry
from framework.probability_cuts import FLOOR, ProbabilityCuts
from framework.runner import load_scene
from framework.scene_loop import frame_inputs, scene_motions
from framework.types import Boxes, Detections

FRAMES = range(0, 154, 8)  # real scene-0 sweeps: cars near and far, some of them low-probability


def _batch(sensor: str, probability: list[float]) -> Detections:
    n = len(probability)
    bev = np.column_stack([np.arange(n, dtype=float), np.zeros(n), np.zeros(n), np.full(n, 2.0), np.full(n, 0.9)])
    return Detections(0, Boxes(bev), np.arange(1, n + 1) / (n + 1), np.array(probability),
                      np.broadcast_to(np.eye(5), (n, 5, 5)), sensor, {"row": np.arange(n)})


def test_floor_settings_set_nested_cutoffs_and_keep_everything_else():
    cuts = ProbabilityCuts.of({"camera_params.min_probability": (0.65, "camera")})
    settings = {"camera": "mono3d", "camera_params": {"path": "x"}, "lidar_params": {}}
    floor = cuts.floor_settings(settings)
    assert floor == {"camera": "mono3d", "camera_params": {"path": "x", "min_probability": FLOOR}, "lidar_params": {}}
    assert settings["camera_params"] == {"path": "x"}  # the run's own settings are not touched
    assert cuts.floor_settings({"camera_params": {"min_probability": 0.3}}) == cuts.floor_settings({})


def test_a_cut_keeps_rows_above_the_threshold_in_order_and_only_on_its_sensor():
    cuts = ProbabilityCuts.of({"min_probability": (0.5, "camera")})
    camera, lidar = _batch("camera", [0.9, 0.2, 0.5, 0.7]), _batch("laser0", [0.1, 0.9])
    cut_camera, cut_lidar = cuts.apply([camera, lidar])
    assert cut_camera.extras["row"].tolist() == [0, 3]  # p = 0.5 is not > 0.5
    assert np.array_equal(cut_camera.boxes.bev, camera.boxes.bev[[0, 3]])
    assert cut_lidar is lidar
    assert cuts.active and not ProbabilityCuts.of({"min_probability": (0.0, None)}).active


@pytest.mark.parametrize("value", [-0.1, 1.0, float("nan")])
def test_a_cutoff_outside_the_unit_interval_is_refused(value):
    with pytest.raises(ValueError, match="probability cutoff"):
        ProbabilityCuts.of({"min_probability": (value, None)})


def _detections(name: str, settings: dict, with_lidar: bool) -> list[tuple[Detections, ...]]:
    """``name``'s batches on a few real scene-0 frames, as the runner would call it."""
    root = KittiTrackingRoot(default_root())
    scene = load_scene(root, 0, 0, 154, 0)
    detector = build_registry().get("detector", name).build(settings)
    detector.start_sequence(scene.info)
    motions, out = scene_motions(scene.info, 0), []
    for frame in FRAMES:
        inputs = frame_inputs(scene.info, frame, 0, 10, motions)
        if with_lidar:
            sweep = read_velodyne(root.root / "training" / "velodyne" / "0000" / f"{frame:06d}.bin.xz", record=False)
            inputs = type(inputs)(inputs.frame, inputs.ego_from_previous, inputs.future_ego, sweep, False,
                                  horizon=inputs.horizon)
        result = detector.detect(inputs)
        out.append((result,) if isinstance(result, Detections) else tuple(result))
    return out


def _assert_identical(got: tuple[Detections, ...], want: tuple[Detections, ...]) -> None:
    assert [b.sensor for b in got] == [b.sensor for b in want]
    for a, b in zip(got, want, strict=True):
        for column in ("score", "probability", "covariance"):
            assert np.array_equal(getattr(a, column), getattr(b, column))
        assert np.array_equal(a.boxes.bev, b.boxes.bev) and a.boxes.has_height == b.boxes.has_height
        if b.boxes.has_height:
            assert np.array_equal(a.boxes.z, b.boxes.z) and np.array_equal(a.boxes.half_height, b.boxes.half_height)
        assert set(a.extras) == set(b.extras)
        for key in b.extras:
            assert np.array_equal(a.extras[key], b.extras[key])


@pytest.mark.parametrize(("name", "path", "value", "with_lidar"), [
    ("voxeljones", "min_probability", 0.35, True),
    ("mono3d", "min_probability", 0.65, False),
    ("mono3d", "min_probability", 0.65, True),  # ground planes from the sweep
    ("fusion", "camera_params.min_probability", 0.65, True),
])
def test_the_floor_cut_at_a_cutoff_is_the_detector_run_at_it(name, path, value, with_lidar):
    cut_settings = ProbabilityCuts.of({path: (value, None)}).floor_settings({})
    parent, _, leaf = path.rpartition(".")
    if parent:
        cut_settings[parent][leaf] = value
    else:
        cut_settings[leaf] = value
    direct = _detections(name, cut_settings, with_lidar)
    detector = build_registry().get("detector", name).build(cut_settings)
    cuts = ProbabilityCuts.of(detector.probability_cutoffs())
    assert [p for p, _, _ in cuts.cuts] == [path] and cuts.active
    floor = _detections(name, cuts.floor_settings(cut_settings), with_lidar)
    assert sum(len(b) for f in floor for b in f) > sum(len(b) for f in direct for b in f)  # the cut drops some
    for got, want in zip((cuts.apply(f) for f in floor), direct, strict=True):
        _assert_identical(got, want)


def _run(tmp_path: Path, results: str, *overrides: str) -> tuple[dict, Path]:
    out = tmp_path / results
    cmd = [sys.executable, "run.py", f"results_dir={out}", "progress=false", "detector=voxeljones", "tracker=pdfmht",
           'dataset.scenes=["0:0-40"]', "dataset.lidar=real", *overrides]
    proc = subprocess.run(cmd, cwd=REPO_ROOT, capture_output=True, text=True, timeout=600,
                          env={**os.environ, "MPLBACKEND": "Agg"})
    assert proc.returncode == 0, proc.stdout + proc.stderr
    path = next(out.rglob("metrics.json"))
    return json.loads(path.read_text()), path.parent


def test_runs_that_differ_in_a_cutoff_share_one_entry_and_equal_the_uncached_run(tmp_path: Path):
    cache = f"dataset.detection_cache={tmp_path / 'detections'}"
    first, _ = _run(tmp_path, "a", cache)  # computes at the floor, tracks at 0.03
    served, served_dir = _run(tmp_path, "b", cache, "detector.min_probability=0.35")
    fresh, fresh_dir = _run(tmp_path, "c", "dataset.detection_cache=", "detector.min_probability=0.35")
    assert first["detection_cache"] == {"computed": 1, "from_cache": 0}
    assert served["detection_cache"] == {"computed": 0, "from_cache": 1}
    assert served["mota"] == fresh["mota"] and served["hota"] == fresh["hota"]
    for name in ("estimates/0000.txt", "predictions/0000.txt"):
        assert (served_dir / name).read_bytes() == (fresh_dir / name).read_bytes()
