"""The prediction horizon is set in one place, ``eval.prediction_frames`` (issue 16).

Before, each tracker had its own ``predict_frames`` beside the evaluation's horizon: with
``tracker.predict_frames=5`` the trackers wrote 5-frame predictions that the evaluation, scoring 10
frames ahead, never read, and the prediction panel silently went empty.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from framework.kitti.layout import KittiTrackingRoot, default_root
from framework.runner import frame_inputs, load_scene, run_scene
from plugins.detectors.pointrcnn import PointRCNN, PointRCNNParams
from plugins.trackers.ab3dmot import AB3DMOT, AB3DMOTParams
from plugins.trackers.no_tracking import NoTracking, NoTrackingParams
from plugins.trackers.pdfmht.params import PDFMHTParams
from plugins.trackers.pdfmht.tracker import PDFMHT

REPO = Path(__file__).resolve().parents[2]


def _run(tmp_path: Path, *overrides: str) -> subprocess.CompletedProcess:
    """``python run.py <overrides>`` on scene 0, into ``tmp_path/run``."""
    argv = [sys.executable, str(REPO / "run.py"), *overrides, "dataset.scenes=[0]", "progress=false",
            f"hydra.run.dir={tmp_path / 'run'}"]
    return subprocess.run(argv, capture_output=True, text=True, cwd=tmp_path, timeout=300,
                          env={**os.environ, "MPLBACKEND": "Agg", "HYDRA_FULL_ERROR": "0"})


@pytest.mark.parametrize("horizon", [0, 5, 10])
@pytest.mark.parametrize("make", [lambda: PDFMHT(PDFMHTParams()), lambda: AB3DMOT(AB3DMOTParams()),
                                  lambda: NoTracking(NoTrackingParams())], ids=["pdfmht", "ab3dmot", "none"])
def test_every_tracker_predicts_at_the_runners_horizon(make, horizon: int) -> None:
    root = default_root()
    scene = load_scene(KittiTrackingRoot(root), 0, 0, 30, 0)
    detector = PointRCNN(PointRCNNParams(path=str(root / "detections" / "pointrcnn")))
    estimates, _ = run_scene(detector, make(), scene.info, 0, 30, horizon)
    keys = {k for e in estimates for k in e.predicted}
    assert keys == (set() if horizon == 0 else {horizon})


def test_frame_inputs_carry_the_horizon() -> None:
    scene = load_scene(KittiTrackingRoot(default_root()), 0, 0, 30, 0)
    assert frame_inputs(scene.info, 3, 0, 7, None).horizon == 7


def test_eval_prediction_frames_moves_the_whole_panel(tmp_path: Path) -> None:
    result = _run(tmp_path, "tracker=ab3dmot", "eval.prediction_frames=5")
    assert result.returncode == 0, result.stderr
    curves = pd.read_csv(tmp_path / "run" / "prediction_curves.csv")
    assert len(curves) and curves["recall"].max() > 0  # scored: the predictions are where the evaluation looks


def test_a_tracker_horizon_key_is_refused_in_one_line(tmp_path: Path) -> None:
    result = _run(tmp_path, "tracker=pdfmht", "tracker.predict_frames=5")
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode == 2 and len(lines) == 1 and "predict_frames" in lines[0], result.stderr
