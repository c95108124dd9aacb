"""Detector ``csv_cars``: car detections replayed from AB3DMOT-style CSV files, with a stricter cutoff.

An example of a third-party detector (docs/writing_plugins.md walks through it). It reads the saved
PointRCNN detections embedded with PersistBench (``<dataset.root>/detections/pointrcnn/NNNN.txt``, one file
per sequence) with its own reader, to show what a detector owes the framework:

* boxes converted from KITTI's rectified camera frame (x right, y down, z forward; full sizes; bottom
  centre) to the BEV frame (x forward, y left, z up; *half* sizes; box centre);
* a calibrated probability in (0, 1] per detection and a ``(5, 5)`` measurement noise;
* every file it reads recorded with :func:`record_input`, so a cached result knows its inputs;
* a malformed line reported as an :class:`InputError` naming the file and the line.

The detections are the real PointRCNN outputs; only the cutoff differs from the built-in ``pointrcnn``
(p > 0.3 instead of p > 0.03), which trades recall for precision.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from framework.api import (
    Boxes,
    Detections,
    Detector,
    DetectorSpec,
    FrameInputs,
    InputError,
    SequenceInfo,
    hookimpl,
    param,
    record_input,
    wrap_angle,
)

#: The AB3DMOT type code of a car (its files also hold pedestrians and cyclists).
CAR = 2


@dataclass
class CsvCarsParams:
    """Config keys ``detector.*`` of ``csv_cars``."""

    #: folder of NNNN.txt files; empty = the embedded PointRCNN detections
    path: str = param("", path=True)
    min_probability: float = param(0.3, ge=0, lt=1)  #: keep detections with p > this
    score_offset: float = param(3.0)  #: p = sigmoid(score − offset), capped at 0.99 (the paper's calibration)
    #: standard deviations of x, y [m], heading [rad], half length, half width [m]
    noise_std: list[float] = param([0.4, 0.4, 0.2, 0.5, 0.25], gt=0, length=5)


class CsvCars(Detector):
    """Reads a sequence's file at ``start_sequence`` and serves its frames."""

    provenance = "real PointRCNN detections (AB3DMOT's saved outputs), read by the csv_cars example plugin"
    is_stand_in = False

    def __init__(self, params: CsvCarsParams) -> None:
        self.params = params
        self._covariance = np.diag(np.square(np.asarray(params.noise_std, np.float64)))
        self._rows = np.zeros((0, 15))

    def start_sequence(self, info: SequenceInfo) -> None:
        """Read ``<path>/NNNN.txt``: frame, type, x1, y1, x2, y2, score, h, w, l, x, y, z, rotation_y, alpha."""
        folder = Path(self.params.path) if self.params.path else _embedded_detections()
        path = folder / f"{info.sequence:04d}.txt"
        try:
            text = path.read_text()
        except OSError as error:
            raise InputError(path, f"cannot read detections ({error.strerror}); set detector.path") from None
        record_input(path, text)
        rows = []
        for number, line in enumerate(text.splitlines(), start=1):
            try:
                values = [float(cell) for cell in line.split(",")]
            except ValueError:
                values = []
            if len(values) != 15 or not np.isfinite(values).all():
                raise InputError(path, "expected 15 comma-separated finite numbers", line=number)
            rows.append(values)
        table = np.array(rows).reshape(-1, 15)
        self._rows = table[table[:, 1] == CAR]

    def detect(self, inputs: FrameInputs) -> Detections:
        """This frame's cars in the BEV frame, calibrated and cut at ``min_probability``."""
        p = self.params
        rows = self._rows[self._rows[:, 0] == inputs.frame]
        probability = np.minimum(1 / (1 + np.exp(p.score_offset - rows[:, 6])), 0.99)
        rows, probability = rows[probability > p.min_probability], probability[probability > p.min_probability]
        h, w, length = rows[:, 7], rows[:, 8], rows[:, 9]
        x_cam, y_cam, z_cam = rows[:, 10], rows[:, 11], rows[:, 12]
        bev = np.column_stack([z_cam, -x_cam, wrap_angle(1.5 * np.pi - rows[:, 13]), length / 2, w / 2])
        boxes = Boxes(bev, z=h / 2 - y_cam, half_height=h / 2)  # KITTI's y is the bottom, pointing down
        n = len(rows)
        return Detections(inputs.frame, boxes, score=rows[:, 6], probability=probability,
                          covariance=np.broadcast_to(self._covariance, (n, 5, 5)), sensor="pointrcnn",
                          extras={"bbox2d": rows[:, 2:6]})


def _embedded_detections() -> Path:
    """The PointRCNN detections embedded with PersistBench (the default ``dataset.root``)."""
    from framework.kitti.layout import default_root

    return default_root() / "detections" / "pointrcnn"


@hookimpl
def persistbench_detectors() -> list[DetectorSpec]:
    """The ``csv_cars`` detector (``detector=csv_cars``)."""
    return [DetectorSpec(name="csv_cars", factory=CsvCars, params=CsvCarsParams,
                         summary="example plugin: saved PointRCNN cars from AB3DMOT CSV, cut at p > 0.3")]
