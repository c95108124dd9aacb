"""A run's KITTI text outputs in the standard KITTI 2-D evaluation (TrackEval), and ``mode=export``.

Why these together: both read one short real run (AB3DMOT on PointRCNN, frames 100-153 of scene 0), made once.
The 2-D evaluation must see the tracker's own estimate (heights, the detections' image boxes): the same
run written the old way (flat 1.7 m boxes on the ground, 2-D boxes projected from them) scores far lower.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from framework.errors import ConfigError, InputError
from framework.estimates import EstimateTable
from framework.export import export_run, read_run
from framework.kitti.calib import read_calibration

REPO = Path(__file__).resolve().parents[2]
DATA = REPO / "data" / "kitti"
SCENE = '["0:100-153"]'


def run_cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "MPLBACKEND": "Agg", "HYDRA_FULL_ERROR": "0"}
    return subprocess.run([sys.executable, str(REPO / "run.py"), *args, "progress=false"], capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=300)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    cwd = tmp_path_factory.mktemp("kitti_outputs")
    result = run_cli("tracker=ab3dmot", f"dataset.scenes={SCENE}", f"hydra.run.dir={cwd / 'run'}", cwd=cwd)
    assert result.returncode == 0, result.stderr
    return cwd / "run"


def test_rows_carry_the_trackers_heights_and_the_detections_image_boxes(run_dir: Path) -> None:
    table = EstimateTable.read_kitti_text(run_dir / "estimates" / "0000.txt")
    height = 2 * table.half_height
    assert np.isfinite(height).all() and np.ptp(height) > 0.2  # AB3DMOT's own h, not 1.7 everywhere
    detections = np.loadtxt(DATA / "detections" / "pointrcnn" / "0000.txt", delimiter=",")
    first = table.frame == table.frame.min()  # every track at its first frame reports its birth detection
    at_first = detections[detections[:, 0] == table.frame.min(), 2:6]
    for box in table.bbox2d[first]:
        assert np.abs(at_first - box).max(axis=1).min() < 0.01
    prediction = (run_dir / "predictions" / "0000.txt").read_text().splitlines()[0].split()
    assert prediction[10] != "1.700000"  # predictions carry the current height too


def flat_copy(run_dir: Path, out: Path) -> Path:
    """The run's estimates written as before issue 18: BEV only, flat heights, projected 2-D boxes."""
    table = EstimateTable.read_kitti_text(run_dir / "estimates" / "0000.txt")
    flat = EstimateTable(table.frame, table.track_id, table.boxes, table.score)
    flat.to_kitti_text(out / "0000.txt", read_calibration(DATA / "training" / "calib" / "0000.txt"))
    return out


def test_trackeval_kitti_2d_scores_the_run_fairly(run_dir: Path, tmp_path: Path) -> None:
    pytest.importorskip("trackeval", reason="the KITTI 2-D check needs TrackEval (pip install --no-deps trackeval)")
    from framework.kitti2d import kitti_2d_of_run

    ours = kitti_2d_of_run(run_dir)
    flat = kitti_2d_of_run(run_dir, files=flat_copy(run_dir, tmp_path))
    # Measured: HOTA 75.1 / MOTA 78.6 (ours) against 55.5 / 63.8 (flat) on these 53 frames.
    assert ours["HOTA"] > 70 and ours["MOTA"] > 70, ours
    assert ours["HOTA"] > flat["HOTA"] + 10 and ours["MOTA"] > flat["MOTA"] + 10, (ours, flat)
    assert ours["CLR_TP"] + ours["CLR_FN"] == 210  # the cut ground truth: cars of frames 100-152 only
    assert set(ours["per_sequence"]) == {"0000"}


def test_export_keeps_the_rows_at_or_above_the_runs_threshold(run_dir: Path, tmp_path: Path) -> None:
    result = run_cli("mode=export", f"export.run={run_dir}", f"export.out={tmp_path / 'sub'}", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "exported" in result.stdout
    threshold = read_run(run_dir)["threshold"]
    lines = (run_dir / "estimates" / "0000.txt").read_text().splitlines()
    expected = [line for line in lines if float(line.split()[17]) >= threshold]
    assert 0 < len(expected) < len(lines)
    assert sorted(os.listdir(tmp_path / "sub" / "data")) == ["0000.txt"]
    assert (tmp_path / "sub" / "data" / "0000.txt").read_text().splitlines() == expected


def test_export_refuses_what_is_not_a_run(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no such run directory"):
        export_run(tmp_path / "missing", tmp_path / "out")
    with pytest.raises(InputError, match=r"metrics\.json"):
        export_run(tmp_path, tmp_path / "out")
    (tmp_path / "metrics.json").write_text('{"scenes": [[0, 0, 10]], "threshold": null}')
    with pytest.raises(InputError, match="threshold"):
        export_run(tmp_path, tmp_path / "out")
    (tmp_path / "metrics.json").write_text('{"scenes": [[0, 0, 10]], "threshold": 0.5}')
    with pytest.raises(InputError, match=r"0000\.txt"):
        export_run(tmp_path, tmp_path / "out")
    result = run_cli("mode=export", cwd=tmp_path)
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode == 2 and lines == ["error: export.run is required: python run.py mode=export "
                                                "export.run=<run dir> [export.out=<dir>]"], result.stderr
