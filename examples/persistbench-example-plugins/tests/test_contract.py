"""The example plugins honour PersistBench's plugin contract, and PersistBench finds them once installed.

Run from this folder after ``pip install .``: ``python -m pytest -q tests``. The contract suite
(:mod:`framework.testing`) runs each plugin on a few real frames of the embedded KITTI scene 0000.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from persistbench_example import csv_cars, nearest

from framework.api import Boxes, Detections, FrameInputs, InputError, Tracker
from framework.plugins import build_registry, make_plugin_manager
from framework.testing import check_detector, check_tracker, contract_scene


def test_the_tracker_honours_the_contract() -> None:
    (spec,) = nearest.persistbench_trackers()
    check_tracker(spec, frames=8)
    check_tracker(spec, {"gate": 4.0, "max_misses": 0}, frames=8)


def test_the_detector_honours_the_contract() -> None:
    (spec,) = csv_cars.persistbench_detectors()
    check_detector(spec, frames=5)


def test_an_installed_package_registers_both_plugins() -> None:
    """The entry point names the package; PersistBench registers its two modules (pip install . first)."""
    registry = build_registry(make_plugin_manager(autoload=True))
    assert registry.origin[("tracker", "nearest")] == "nearest"
    assert registry.origin[("detector", "csv_cars")] == "csv_cars"


def test_the_detector_reads_what_the_builtin_reads() -> None:
    """Same file, same calibration: above the stricter cutoff and inside the built-in's region of interest
    (x < 57 m, |y| < 48 m), the boxes are the built-in pointrcnn's."""
    registry = build_registry(make_plugin_manager(autoload=False))
    scene = contract_scene(frames=20, first=0)
    ours = csv_cars.CsvCars(csv_cars.CsvCarsParams())
    builtin = registry.get("detector", "pointrcnn").build({"path": str(csv_cars._embedded_detections())})
    ours.start_sequence(scene.info)
    builtin.start_sequence(scene.info)
    compared = 0
    for frame in range(20):
        inputs = _inputs(frame)
        a, b = ours.detect(inputs), builtin.detect(inputs)
        b = b.take(np.flatnonzero(b.probability > 0.3))
        a = a.take(np.flatnonzero((a.boxes.bev[:, 0] < 57) & (np.abs(a.boxes.bev[:, 1]) < 48)))
        assert isinstance(a, Detections) and len(a) == len(b)
        np.testing.assert_allclose(a.boxes.bev, b.boxes.bev, atol=1e-12)
        np.testing.assert_allclose(a.boxes.z, b.boxes.z, atol=1e-12)
        np.testing.assert_array_equal(a.probability, b.probability)
        compared += len(a)
    assert compared > 20


def test_a_coasting_track_keeps_its_velocity() -> None:
    """A car moving 1 m per frame, missed once, is predicted where it went on to (constant velocity)."""
    tracker: Tracker = nearest.Nearest(nearest.NearestParams(alpha=1.0, beta=1.0))
    tracker.start_sequence(None)
    estimates = [tracker.step(_inputs(k), [] if k == 3 else [_car(k, 10.0 + k)]) for k in range(5)]
    assert [e.track_id.tolist() for e in estimates] == [[1]] * 5
    assert estimates[3].boxes.bev[0, 0] == pytest.approx(13.0)
    assert estimates[3].score[0] < estimates[2].score[0]


def _car(frame: int, x: float) -> Detections:
    return Detections(frame, Boxes(np.array([[x, 2.0, 0.0, 2.0, 0.9]]), np.array([-0.8]), np.array([0.8])),
                      np.array([5.0]), np.array([0.9]), np.eye(5)[None] * 0.1, "test")


def _inputs(frame: int) -> FrameInputs:
    """The inputs of ``frame`` for a parked ego car, with the paper's 1-second prediction horizon."""
    return FrameInputs(frame, np.eye(4), np.tile(np.eye(4), (10, 1, 1)), horizon=10)


def test_a_malformed_line_names_the_file_and_the_line(tmp_path: Path) -> None:
    good = "0,2,1,1,2,2,5,1.5,1.6,4,0,1.6,10,0,0"
    (tmp_path / "0000.txt").write_text(f"{good}\n{good.replace(',5,', ',five,')}\n")
    detector = csv_cars.CsvCars(csv_cars.CsvCarsParams(path=str(tmp_path)))
    with pytest.raises(InputError, match=r"0000\.txt:2: expected 15 comma-separated finite numbers$"):
        detector.start_sequence(contract_scene(frames=1).info)
