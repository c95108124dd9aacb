"""The detection cache: a run served from it is the run that computes, and a changed input is never served stale."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from framework.config import REPO_ROOT
from framework.detection_cache import DetectionCache, _pack, _unpack, scene_key
from framework.types import Boxes, Detections

SCENE = 'dataset.scenes=["0:0-30"]'
TIMINGS = {"tracker_seconds", "tracker_fps", "detector_ms_per_frame", "compile_seconds", "compilations",
           "evaluation_seconds", "startup_seconds", "detection_cache"}


def _batch(frame: int, n: int, height: bool, extras: bool) -> Detections:
    rng = np.random.default_rng(frame * 10 + n)
    bev = np.column_stack([rng.normal(20, 5, n), rng.normal(0, 5, n), rng.normal(0, 1, n), np.full(n, 2.0),
                           np.full(n, 0.9)])
    boxes = Boxes(bev, rng.normal(-1, 0.1, n), np.full(n, 0.8)) if height else Boxes(bev)
    return Detections(frame, boxes, rng.random(n), rng.random(n) * 0.9 + 0.05,
                      np.broadcast_to(np.eye(5) * 0.1, (n, 5, 5)), "lidar" if height else "camera",
                      {"bbox2d": rng.random((n, 4)) * 100} if extras else {})


def test_pack_and_unpack_give_the_same_batches_bit_for_bit():
    frames = [(_batch(0, 3, True, True), _batch(0, 2, False, False)), (), (_batch(2, 0, True, False),),
              (_batch(3, 4, False, True),)]
    arrays, meta = _pack(frames)
    back = _unpack(arrays, json.loads(json.dumps(meta)), len(frames))
    assert [len(f) for f in back] == [len(f) for f in frames]
    for got_frame, want_frame in zip(back, frames, strict=True):
        for got, want in zip(got_frame, want_frame, strict=True):
            assert (got.frame, got.sensor, got.boxes.has_height) == (want.frame, want.sensor, want.boxes.has_height)
            for name in ("score", "probability", "covariance"):
                assert np.array_equal(getattr(got, name), getattr(want, name))
            assert np.array_equal(got.boxes.bev, want.boxes.bev)
            if want.boxes.has_height:
                assert np.array_equal(got.boxes.z, want.boxes.z)
            assert set(got.extras) == set(want.extras)
            for key in want.extras:
                assert np.array_equal(got.extras[key], want.extras[key])


def test_an_entry_whose_input_changed_is_not_served(tmp_path: Path):
    source = tmp_path / "sweep.bin"
    source.write_bytes(b"abc")
    cache = DetectionCache(tmp_path / "cache")
    key = scene_key({"scene": [0, 0, 1]}, {})
    from framework.inputs import file_digest

    cache.store(key, [(_batch(0, 2, True, False),)], {str(source): file_digest(source)}, [], 1.5)
    assert cache.load(key, 1) is not None and cache.load(key, 1).seconds == 1.5
    assert cache.load(key, 2) is None  # another frame count: another scene
    source.write_bytes(b"abd")
    assert cache.load(key, 1) is None


def test_the_key_depends_on_the_files_read_before_the_scene(tmp_path: Path):
    a = scene_key({"detector": "voxeljones"}, {"/m.model": "1"})
    assert a == scene_key({"detector": "voxeljones"}, {"/m.model": "1"})
    assert a != scene_key({"detector": "voxeljones"}, {"/m.model": "2"})
    assert a != scene_key({"detector": "fusion"}, {"/m.model": "1"})


def _run(tmp_path: Path, results: str, *overrides: str) -> tuple[dict, Path]:
    """A short fusion run (real lidar of scene 0: the slow detector the cache is for) in its own results folder."""
    out = tmp_path / results
    cmd = [sys.executable, "run.py", f"results_dir={out}", "progress=false", "detector=fusion", "tracker=pdfmht",
           SCENE, "dataset.lidar=real", *overrides]
    proc = subprocess.run(cmd, cwd=REPO_ROOT, capture_output=True, text=True, timeout=600,
                          env={**os.environ, "MPLBACKEND": "Agg"})
    assert proc.returncode == 0, proc.stdout + proc.stderr
    path = next(out.rglob("metrics.json"))
    return json.loads(path.read_text()), path.parent


@pytest.mark.parametrize("tracker_settings", [(), ("tracker.genuity=false",)])
def test_a_run_served_from_the_cache_is_the_run_that_computes(tmp_path: Path, tracker_settings):
    cache = f"dataset.detection_cache={tmp_path / 'detections'}"
    first, _ = _run(tmp_path, "a", cache)  # computes and stores (always the base tracker settings)
    served, served_dir = _run(tmp_path, "b", cache, *tracker_settings)
    fresh, fresh_dir = _run(tmp_path, "c", "dataset.detection_cache=", *tracker_settings)
    assert first["detection_cache"] == {"computed": 1, "from_cache": 0}
    assert served["detection_cache"] == {"computed": 0, "from_cache": 1}
    assert fresh["detection_cache"] is None
    differs = [k for k in set(served) | set(fresh) if k not in TIMINGS and served.get(k) != fresh.get(k)]
    assert differs == []  # metrics, inputs (replayed from the entry), identity, config hash
    for name in ("estimates/0000.txt", "predictions/0000.txt"):
        assert (served_dir / name).read_bytes() == (fresh_dir / name).read_bytes()


def test_a_subselecting_voxeljones_is_never_cached():
    from framework.plugins import build_registry

    spec = build_registry().get("detector", "voxeljones")
    assert spec.build({}).cacheable
    assert not spec.build({"subselect": 0.33}).cacheable
