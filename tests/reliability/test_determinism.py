"""The same command twice gives the same numbers (issue 9 §4): every tracker, and the lidar simulator.

``metrics.json`` must be byte-identical once the wall-clock figures are removed, and the written
estimate tables byte-identical. Runs go to separate results folders (and, for the simulator,
separate sweep caches, so the second run simulates again instead of reading the first one's cache).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from framework.config import REPO_ROOT
from framework.kitti.layout import default_root
from framework.lidar.simulator import SimulatorParams, simulate_tracking_frame

#: Wall-clock figures: the only keys allowed to differ between two identical runs.
TIMING_KEYS = ("tracker_seconds", "tracker_fps", "detector_ms_per_frame", "compile_seconds", "compilations",
               "evaluation_seconds", "startup_seconds")  # compilations: numba compiles or loads its cache


def _run(results: Path, *overrides: str) -> None:
    cmd = [sys.executable, "run.py", f"results_dir={results}", "progress=false", *overrides]
    proc = subprocess.run(cmd, cwd=REPO_ROOT, capture_output=True, text=True, timeout=600,
                          env={**os.environ, "MPLBACKEND": "Agg"})
    assert proc.returncode == 0, proc.stdout + proc.stderr


def _without_timings(path: Path) -> str:
    metrics = json.loads(path.read_text())
    for key in TIMING_KEYS:
        metrics.pop(key)
    # The two runs read their inputs from different folders (each its own sweep cache): compare the digests
    # of the files they read, not the paths.
    metrics["inputs"]["files"] = sorted(metrics["inputs"]["files"].values())
    metrics["inputs"].pop("sha256")
    metrics["inputs"]["derived"] = len(metrics["inputs"]["derived"])
    return json.dumps(metrics, sort_keys=True)


def _same_runs(a: Path, b: Path) -> list[str]:
    runs = sorted(p.relative_to(a) for p in a.rglob("metrics.json"))
    assert runs and runs == sorted(p.relative_to(b) for p in b.rglob("metrics.json"))
    for rel in runs:
        assert _without_timings(a / rel) == _without_timings(b / rel), f"{rel} differs beyond timings"
        for table in sorted((a / rel.parent / "estimates").glob("*.txt")):
            assert table.read_bytes() == (b / rel.parent / "estimates" / table.name).read_bytes(), table.name
    return [str(r.parent) for r in runs]


def test_every_tracker_gives_identical_results_twice(tmp_path: Path) -> None:
    grid = ("+experiment=smoke", "tracker=pdfmht,ab3dmot,none", "hydra.sweeper.params.tracker=pdfmht")
    _run(tmp_path / "a", *grid)
    _run(tmp_path / "b", *grid)
    runs = _same_runs(tmp_path / "a", tmp_path / "b")
    assert len(runs) == 3


@pytest.mark.slow
def test_simulated_lidar_and_voxeljones_are_identical_twice(tmp_path: Path) -> None:
    for name in ("a", "b"):
        _run(tmp_path / name, "detector=voxeljones", "tracker=pdfmht", 'dataset.scenes=["0:100-112"]',
             "dataset.lidar=simulated", f"dataset.lidar_cache={tmp_path / name / 'cache'}")
    assert len(_same_runs(tmp_path / "a", tmp_path / "b")) == 1


def test_simulator_sweeps_are_a_function_of_the_seed() -> None:
    root = default_root()
    first = simulate_tracking_frame(root, 0, 120, SimulatorParams(seed=0))
    again = simulate_tracking_frame(root, 0, 120, SimulatorParams(seed=0))
    other = simulate_tracking_frame(root, 0, 120, SimulatorParams(seed=1))
    assert first.tobytes() == again.tobytes()
    assert first.shape != other.shape or not np.array_equal(first, other)
