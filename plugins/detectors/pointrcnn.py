"""Detector ``pointrcnn``: saved PointRCNN car detections, with the paper's calibration and noise.

PointRCNN itself needs a GPU; like the authors, we replay its saved outputs. Both formats are read:
one comma-separated file per sequence (AB3DMOT's, the embedded default) and KITTI-object text, one
file per frame (PointRCNN's own output; see :func:`framework.kitti.detections.read_detections`).

Each detection gets (SPEC §1.3–1.4):

* probability p = min(sigmoid(score − 3), 0.99), fitted by the authors from matched/unmatched score
  densities; detections with p ≤ 0.03 are dropped;
* the paper's region of interest: x < 57 m and |y| < 48 m (the occupancy grid's extent);
* a diagonal measurement noise with standard deviations (0.4, 0.4, 0.2, 0.5, 0.25) for
  (x, y, heading, half length, half width), the authors' final v2 values.

Data caveat: the embedded detections are AB3DMOT's PointRCNN, trained on the KITTI object train
split, which may share drives with tracking scenes 0–9; the paper's own PointRCNN was trained
without them and its files are not public. Results are real detections, but not the paper's.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from framework.api import (
    ConfigError,
    Detections,
    Detector,
    DetectorSpec,
    FrameInputs,
    InputError,
    SequenceInfo,
    hookimpl,
    param,
)
from framework.kitti.detections import RawDetections, read_detections


@dataclass
class PointRCNNParams:
    """Config keys ``detector.*`` of ``pointrcnn`` (``conf/detector/pointrcnn.yaml``)."""

    path: str = param("", path=True)  #: folder of saved detections; empty = ``<dataset.root>/detections/pointrcnn``
    score_offset: float = param(3.0)  #: p = sigmoid(score − offset)  (SPEC §1.4)
    max_probability: float = param(0.99, gt=0, le=1)  #: probabilities are clipped to at most this
    min_probability: float = param(0.03, ge=0, lt=1)  #: keep p > this
    max_x: float = param(57.0)  #: region of interest: keep x < this [m]
    max_abs_y: float = param(48.0, ge=0)  #: keep |y| < this [m]
    #: x, y, θ, l/2, w/2
    noise_std: list[float] = param([0.4, 0.4, 0.2, 0.5, 0.25], gt=0, length=5)


def score_to_probability(score: np.ndarray, offset: float = 3.0, cap: float = 0.99) -> np.ndarray:
    """The authors' PointRCNN calibration, min(sigmoid(score − offset), cap)."""
    return np.minimum(1.0 / (1.0 + np.exp(-(np.asarray(score, np.float64) - offset))), cap)


class PointRCNN(Detector):
    """Replays saved PointRCNN detections sequence by sequence."""

    provenance = "real PointRCNN detections (AB3DMOT's saved outputs)"
    is_stand_in = False

    def __init__(self, params: PointRCNNParams) -> None:
        self.params = params
        if len(params.noise_std) != 5 or min(params.noise_std) <= 0:
            raise ConfigError(f"detector.noise_std must be 5 positive numbers, got {params.noise_std}")
        self._covariance = np.diag(np.square(np.asarray(params.noise_std, np.float64)))
        self._frames: dict[int, RawDetections] = {}

    def start_sequence(self, info: SequenceInfo) -> None:
        """Read this sequence's detection file(s) once."""
        folder = Path(self.params.path)
        if not folder.is_dir():
            raise InputError(folder, "detection folder not found (set detector.path=<folder of saved detections>)")
        self._frames = read_detections(folder, info.sequence)

    def detect(self, inputs: FrameInputs) -> Detections:
        """Detections of one frame after calibration and the region of interest."""
        raw = self._frames.get(inputs.frame)
        if raw is None or len(raw.score) == 0:
            return Detections.empty(inputs.frame, "pointrcnn")
        p = self.params
        prob = score_to_probability(raw.score, p.score_offset, p.max_probability)
        bev = raw.boxes.bev
        keep = (prob > p.min_probability) & (bev[:, 0] < p.max_x) & (np.abs(bev[:, 1]) < p.max_abs_y)
        n = int(keep.sum())
        # Rows of the checked file arrays, new arrays made here: the runner checks the batch once.
        return Detections.trusted(inputs.frame, raw.boxes.take(keep), raw.score[keep], prob[keep],
                                  np.broadcast_to(self._covariance, (n, 5, 5)), "pointrcnn",
                                  {"bbox2d": raw.bbox2d[keep]})


@hookimpl
def persistbench_detectors() -> list[DetectorSpec]:
    """The built-in ``pointrcnn`` detector."""
    return [DetectorSpec(name="pointrcnn", factory=PointRCNN, params=PointRCNNParams,
                         summary="saved PointRCNN car detections (real), calibrated as the paper")]
