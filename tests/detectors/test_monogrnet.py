"""monogrnet: per-frame KITTI-object files (made from tracking labels), the fusion model, errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from framework.errors import ConfigError, InputError
from framework.kitti.calib import read_calibration
from framework.kitti.labels import LABEL_COLUMNS
from framework.kitti.layout import default_root
from framework.types import FrameInputs, SequenceInfo, wrap_angle
from plugins.detectors import monogrnet
from plugins.detectors.monogrnet import MonoGRNet, MonoGRNetParams, score_to_probability

ROOT = default_root()
SCORES = (0.1, 0.35, 0.7, 0.9, 1.0)


def label_rows(sequence: int, frames: range) -> dict[int, list[list[str]]]:
    """Tracking label lines of ``frames`` (no DontCare: a detector reports objects), split into cells."""
    out: dict[int, list[list[str]]] = {f: [] for f in frames}
    for line in (ROOT / "training" / "label_02" / f"{sequence:04d}.txt").read_text().splitlines():
        cells = line.split()
        if len(cells) == len(LABEL_COLUMNS) - 1 and int(cells[0]) in out and cells[2] != "DontCare":
            out[int(cells[0])].append(cells)
    return out


def object_line(cells: list[str], score: float) -> str:
    """A KITTI-object detection line (type ... rot_y score) from a tracking label line."""
    return " ".join([*cells[2:17], f"{score:.4f}"])


def write_frames(folder: Path, sequence: int, frames: range, layout: str = "subfolder") -> dict[int, list]:
    """One MonoGRNet-style file per frame from the labels; returns the Car cells and scores per frame."""
    cars: dict[int, list] = {}
    for frame, rows in label_rows(sequence, frames).items():
        lines, cars[frame] = [], []
        for k, cells in enumerate(rows):
            score = SCORES[k % len(SCORES)]
            lines.append(object_line(cells, score))
            if cells[2] == "Car":
                cars[frame].append((cells, score))
        name = f"{sequence:04d}/{frame:06d}.txt" if layout == "subfolder" else f"{sequence:02d}f{frame:04d}.txt"
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_text("\n".join(lines) + "\n")
    return cars


def start(folder: Path, sequence: int = 0, **params: object) -> MonoGRNet:
    detector = MonoGRNet(MonoGRNetParams(path=str(folder), **params))
    detector.start_sequence(SequenceInfo(sequence, np.arange(5),
                                         read_calibration(ROOT / "training" / "calib" / f"{sequence:04d}.txt"),
                                         np.eye(4)[None]))
    return detector


def frame(f: int) -> FrameInputs:
    return FrameInputs(f, np.eye(4), np.zeros((0, 4, 4)))


def test_probability_mapping_of_the_fusion_code() -> None:
    s = np.array([0.0, 0.35, 0.69, 0.7, 0.9, 1.0, -1.0])
    np.testing.assert_allclose(score_to_probability(s), [0.05, 0.15, 0.05 + 0.69 * 0.2 / 0.7, 0.25, 0.75, 0.995,
                                                         0.005])


@pytest.mark.parametrize("layout", ["subfolder", "pdfmht"])
def test_detections_match_the_labels_they_were_made_from(tmp_path: Path, layout: str) -> None:
    cars = write_frames(tmp_path, 1, range(5), layout)  # sequence 0001: 7 Cars per frame, plus DontCare
    detector = start(tmp_path, sequence=1)
    assert detector.provenance == f"MonoGRNet detections from {tmp_path}" and not detector.is_stand_in
    for f in range(5):
        det = detector.detect(frame(f))
        h, w, length, x, _, z, ry = (np.array([[float(c[i]) for i in range(10, 17)] for c, _ in cars[f]]).T
                                     if cars[f] else np.zeros((7, 0)))
        region = (z > -3) & (z < 57) & (np.abs(x) < 48)
        assert len(det) == int(region.sum()) > 0 and det.sensor == "camera"
        bev = det.boxes.bev
        np.testing.assert_allclose(bev[:, 0], z[region], atol=1e-9)
        np.testing.assert_allclose(bev[:, 1], -x[region], atol=1e-9)
        np.testing.assert_allclose(bev[:, 2], wrap_angle(1.5 * np.pi - ry[region]), atol=1e-9)
        np.testing.assert_allclose(bev[:, 3], np.clip(length[region] / 2, 1.45, 2.45))
        np.testing.assert_allclose(bev[:, 4], np.clip(w[region] / 2, 0.65, 1.2))
        np.testing.assert_allclose(det.boxes.half_height, h[region] / 2)
        scores = np.array([s for _, s in cars[f]])[region]
        np.testing.assert_allclose(det.score, scores)
        np.testing.assert_allclose(det.probability, score_to_probability(scores))
        assert det.extras["bbox2d"].shape == (len(det), 4)


def test_radial_covariance_and_fixed_noise(tmp_path: Path) -> None:
    write_frames(tmp_path, 1, range(1))
    det = start(tmp_path, sequence=1).detect(frame(0))
    assert len(det) >= 5
    los = det.boxes.bev[:, :2] / np.hypot(det.boxes.bev[:, 0], det.boxes.bev[:, 1])[:, None]
    xy = det.covariance[:, :2, :2]
    np.testing.assert_allclose(np.einsum("ni,nij,nj->n", los, xy, los), 4.0)
    normal = np.column_stack([-los[:, 1], los[:, 0]])
    np.testing.assert_allclose(np.einsum("ni,nij,nj->n", normal, xy, normal), 0.4)
    np.testing.assert_allclose(np.einsum("ni,nij,nj->n", los, xy, normal), 0.0, atol=1e-12)
    fixed = np.broadcast_to(np.diag([0.09, 0.36, 0.09]), (len(det), 3, 3))
    np.testing.assert_allclose(det.covariance[:, 2:, 2:], fixed)
    assert not det.covariance[:, :2, 2:].any()


def test_region_and_size_clamps(tmp_path: Path) -> None:
    def line(x: float, z: float, w: float = 1.6, length: float = 4.0) -> str:
        return f"Car 0 0 0 100 150 200 250 1.5 {w} {length} {x} 1.6 {z} 0 0.9"

    (tmp_path / "0001").mkdir()
    (tmp_path / "0001" / "000000.txt").write_text("\n".join([
        line(0, 60), line(50, 30), line(0, -2.5), line(0, -3.5), line(1, 20, w=1.0, length=7.0),
        line(-1, 20, w=3.0, length=2.0), "Pedestrian 0 0 0 100 150 200 250 1.7 0.6 0.8 0 1.6 10 0 0.99"]) + "\n")
    det = start(tmp_path, sequence=1).detect(frame(0))
    np.testing.assert_allclose(det.boxes.bev[:, :2], [[-2.5, 0], [20, -1], [20, 1]])  # x < 57, |y| < 48, x > -3
    np.testing.assert_allclose(det.boxes.bev[:, 3:], [[2.0, 0.8], [2.45, 0.65], [1.45, 1.2]])


def test_frames_without_files_and_empty_files(tmp_path: Path) -> None:
    (tmp_path / "0002").mkdir()
    (tmp_path / "0002" / "000003.txt").write_text("")
    (tmp_path / "0002" / "000001.txt").write_text("Car 0 0 0 100 150 200 250 1.5 1.6 4 0 1.6 20 0 0.9\n")
    detector = start(tmp_path, sequence=2)
    assert [len(detector.detect(frame(f))) for f in range(6)] == [0, 1, 0, 0, 0, 0]


def test_missing_path_says_outputs_are_not_embedded(tmp_path: Path) -> None:
    with pytest.raises(ConfigError) as info:
        MonoGRNet(MonoGRNetParams())
    message = str(info.value)
    assert "not embedded" in message and "detector=mono3d" in message and "detector.path" in message
    assert "\n" not in message
    with pytest.raises(InputError, match=r"nowhere: folder not found; MonoGRNet outputs are not embedded"):
        MonoGRNet(MonoGRNetParams(path=str(tmp_path / "nowhere")))


def test_bad_files_and_params(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"no detection files for sequence 0004: expected .*0004/NNNNNN.txt or "
                                         r".*04fFFFF.txt"):
        start(tmp_path, sequence=4)
    (tmp_path / "0005").mkdir()
    bad = tmp_path / "0005" / "000000.txt"
    bad.write_text("Car 0 0 0 100 150 200 250 1.5 1.6 4 0 1.6 20 0 0.9\nCar 0 0 0 100 150 200 250 1.5 1.6 4 0 1.6\n")
    with pytest.raises(InputError, match=r"000000.txt:2: expected 16 space-separated columns"):
        start(tmp_path, sequence=5)
    with pytest.raises(ConfigError, match="noise_std must be 3 positive numbers"):
        MonoGRNet(MonoGRNetParams(path=str(tmp_path), noise_std=[0.3, 0.6]))
    with pytest.raises(ConfigError, match="half_width_bounds"):
        MonoGRNet(MonoGRNetParams(path=str(tmp_path), half_width_bounds=[1.2, 0.65]))


def test_plugin_hook() -> None:
    (spec,) = monogrnet.persistbench_detectors()
    assert spec.name == "monogrnet" and spec.params is MonoGRNetParams
    with pytest.raises(ConfigError, match="not embedded"):
        spec.build({"name": "monogrnet"})
