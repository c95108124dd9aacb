"""The embedded real KITTI tracking lidar of sequence 0000 (issue 14, item 1): the reader, ``auto``, the failures."""

from __future__ import annotations

import json
import lzma
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from framework.errors import InputError
from framework.evaluation.prepare import EvalParams
from framework.kitti.calib import read_calibration
from framework.kitti.labels import read_tracking_labels
from framework.kitti.layout import default_root
from framework.kitti.lidar import read_velodyne, velodyne_path
from framework.runner import RunSettings, plan_run

REPO = Path(__file__).resolve().parents[2]
ROOT = default_root()


def test_every_frame_of_sequence_0000_ships_as_a_compressed_real_sweep() -> None:
    paths = [velodyne_path(ROOT, 0, frame) for frame in range(154)]
    assert all(p.name.endswith(".bin.xz") and p.is_file() for p in paths)
    for frame in (0, 77, 153):
        points = read_velodyne(paths[frame])
        assert points.dtype == np.float32 and points.shape[1] == 4 and 40_000 < len(points) < 70_000
        azimuth = np.degrees(np.arctan2(points[:, 1], points[:, 0]))
        assert np.abs(azimuth).max() <= 90.0 + 1e-3  # the front half of each sweep (PROVENANCE §9)
        assert 60.0 < np.hypot(points[:, 0], points[:, 1]).max() < 130.0  # HDL-64E range


def _points_in_labelled_vehicles(points: np.ndarray, frame: int, tracks: set[int]) -> int:
    """Points inside the label boxes of ``frame`` of the vehicles ``tracks`` (labels: rectified camera frame)."""
    calib = read_calibration(ROOT / "training" / "calib" / "0000.txt")
    gt = read_tracking_labels(ROOT / "training" / "label_02" / "0000.txt")[frame]
    homogeneous = np.column_stack([points[:, :3], np.ones(len(points))])
    cam = (calib.velo_to_rect @ homogeneous.T)[:3].T  # rectified camera: x right, y down, z forward
    bev = np.column_stack([cam[:, 2], -cam[:, 0]])  # the BEV frame: forward, left
    up = -cam[:, 1]
    total = 0
    for track, (x, y, heading, half_l, half_w), z, half_h in zip(gt.track_id, gt.boxes.bev, gt.boxes.z,
                                                                 gt.boxes.half_height, strict=True):
        if int(track) not in tracks:
            continue
        c, s = np.cos(heading), np.sin(heading)
        dx, dy = bev[:, 0] - x, bev[:, 1] - y
        inside = (np.abs(c * dx + s * dy) <= half_l) & (np.abs(-s * dx + c * dy) <= half_w)
        inside &= (up > z - half_h + 0.3) & (up < z + half_h)  # not the road under the box
        total += int(np.sum(inside))
    return total


def test_sweeps_are_aligned_with_the_labels_frame_for_frame() -> None:
    """Sweep k holds more points inside the label boxes of frame k than inside those of frame k ± 3, for the
    vehicles labelled in all three frames (PROVENANCE §9's test; a one-frame offset would move the peak)."""
    labels = read_tracking_labels(ROOT / "training" / "label_02" / "0000.txt")
    same = shifted = 0
    for frame in (20, 60, 100, 140):
        tracks = set.intersection(*({int(t) for t, d in zip(labels[f].track_id, np.hypot(*labels[f].boxes.bev[:, :2].T),
                                                              strict=True) if t >= 0 and d < 40}
                                    for f in (frame - 3, frame, frame + 3)))
        points = read_velodyne(velodyne_path(ROOT, 0, frame))
        same += _points_in_labelled_vehicles(points, frame, tracks)
        shifted += max(_points_in_labelled_vehicles(points, frame + k, tracks) for k in (-3, 3))
    assert same > 1.2 * shifted > 0, (same, shifted)


def test_a_truncated_or_bomb_xz_sweep_is_one_line(tmp_path: Path) -> None:
    data = velodyne_path(ROOT, 0, 0).read_bytes()
    truncated = tmp_path / "000000.bin.xz"
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match=r"truncated|cannot decompress"):
        read_velodyne(truncated)
    odd = tmp_path / "000001.bin.xz"
    odd.write_bytes(lzma.compress(b"\0" * 17))
    with pytest.raises(InputError, match="multiple of 16"):
        read_velodyne(odd)
    bomb = tmp_path / "000002.bin.xz"
    bomb.write_bytes(lzma.compress(b"\0" * (65 * 2**20)))
    with pytest.raises(InputError, match="more than 64 MB"):
        read_velodyne(bomb)


def _settings(lidar: str, scenes: object, detector: str = "voxeljones") -> RunSettings:
    return RunSettings(detector={"name": detector}, tracker={"name": "pdfmht"}, dataset_root=ROOT, scenes=scenes,
                       eval=EvalParams(), output_dir=Path("/nonexistent/unused"), lidar=lidar, progress=False)


def test_auto_takes_real_sweeps_for_scene_0_and_the_simulator_for_the_others() -> None:
    plan = plan_run(_settings("auto", "paper"))
    assert plan.identity["lidar_per_scene"] == {"0000": "real", **{f"{s:04d}": "simulated" for s in range(1, 10)}}
    assert plan.lidar.is_stand_in_for(1) and not plan.lidar.is_stand_in_for(0)
    assert plan_run(_settings("auto", "paper", detector="pointrcnn")).lidar is None  # nothing needs lidar


def test_real_lidar_for_a_scene_without_sweeps_fails_before_any_work_naming_the_folder() -> None:
    with pytest.raises(InputError, match=r"velodyne/0003: dataset\.lidar=real needs a sweep for every frame"):
        plan_run(_settings("real", [0, 3]))


def test_voxeljones_runs_on_the_real_sweeps_from_a_fresh_tree(tmp_path: Path) -> None:
    """The issue's command, on 30 frames of scene 0 (the whole scene is ``dataset.scenes=[0]``)."""
    result = subprocess.run([sys.executable, str(REPO / "run.py"), "detector=voxeljones", "tracker=pdfmht",
                             "dataset.lidar=real", 'dataset.scenes=["0:110-140"]', "progress=false",
                             f"results_dir={tmp_path}"], capture_output=True, text=True, cwd=tmp_path, timeout=600,
                            env={**os.environ, "MPLBACKEND": "Agg"})
    assert result.returncode == 0, result.stderr
    metrics = json.loads(next(tmp_path.rglob("metrics.json")).read_text())
    assert metrics["data"]["lidar_per_scene"] == {"0000": "real: KITTI velodyne sweeps"}
    assert metrics["data"]["stand_ins"] == [] and metrics["data"]["embedded"] is True and metrics["n_gt"] > 0
