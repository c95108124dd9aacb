"""Detector ``monogrnet``: saved MonoGRNet monocular 3-D car detections, with the authors' fusion model.

MonoGRNet is the camera detector of the paper's fused tracker ("Detector Fusion"). Its outputs are
not public, so they are **not embedded**: point ``detector.path`` at your own, or use
``detector=mono3d``, the embedded stand-in built from real RRC 2-D detections.

Input: KITTI-object text, one file per frame (``type truncated occluded alpha x1 y1 x2 y2 h w l x y
z rot_y score``), as ``<path>/NNNN/NNNNNN.txt`` or PDFMHT's ``<path>/SSfFFFF.txt``; read by
:func:`framework.kitti.detections.read_object_folder` (Cars only). The per-sequence AB3DMOT CSV
layout is not accepted: MonoGRNet writes per-frame files.

Model (the authors' fusion code, SPEC §1.3–1.4):

* probability: s < 0.7 → p = 0.05 + s·0.2/0.7, else p = 2.5·s − 1.5; clipped to [0.005, 0.995];
  fitted by the authors from matched/unmatched score densities; no probability cut;
* region: keep −3 < x < 57 m and |y| < 48 m;
* size: half length clamped to [1.45, 2.45] m and half width to [0.65, 1.2] m (MonoGRNet's
  sizes are noisy, and the tracker must not be fed a 1 m or a 7 m car);
* noise: the position covariance is radial, variance 4 m² along the line of sight from the
  camera and 0.4 m² across it (a monocular detector's range is poor, its bearing good); heading,
  half length and half width independent with std 0.3 rad, 0.6 m, 0.3 m.

Output batches have ``sensor="camera"`` (the fusion tracker's camera update) and the image box in
``extras["bbox2d"]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from framework.api import (
    Boxes,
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
from framework.kitti.detections import RawDetections, read_object_folder
from plugins.detectors.mono3d.geometry import radial_covariance

SENSOR = "camera"

_NOT_EMBEDDED = ("MonoGRNet outputs are not embedded in PersistBench: set detector.path=<folder of MonoGRNet "
                 "KITTI-object files, NNNN/NNNNNN.txt or SSfFFFF.txt> or use detector=mono3d (the embedded "
                 "stand-in from real RRC 2-D detections)")


@dataclass
class MonoGRNetParams:
    """Config keys ``detector.*`` of ``monogrnet`` (defaults: the authors' fusion code, SPEC §1.3–1.4)."""

    path: str = param("", path=True)  #: folder of per-frame MonoGRNet files (required: they are not embedded)
    along_variance: float = param(4.0, gt=0)  #: position variance along the line of sight [m²]
    across_variance: float = param(0.4, gt=0)  #: position variance across the line of sight [m²]
    #: heading, half length, half width
    noise_std: list[float] = param([0.3, 0.6, 0.3], gt=0, length=3)
    #: clamp [m]
    half_length_bounds: list[float] = param([1.45, 2.45], gt=0, length=2)
    #: clamp [m]
    half_width_bounds: list[float] = param([0.65, 1.2], gt=0, length=2)
    min_probability: float = param(0.0, ge=0, lt=1)  #: keep p > this (the authors apply no cut: 0)
    min_x: float = param(-3.0)  #: region of interest, m: min_x < x < max_x, |y| < max_abs_y
    max_x: float = param(57.0)  #: region of interest: keep x < this [m]
    max_abs_y: float = param(48.0, ge=0)  #: region of interest: keep |y| < this [m]


def score_to_probability(score: NDArray) -> NDArray[np.float64]:
    """The authors' MonoGRNet calibration (SPEC §1.4): piecewise linear in the score, clipped."""
    s = np.asarray(score, np.float64)
    p = np.where(s < 0.7, 0.05 + s * 0.2 / 0.7, 2.5 * s - 1.5)
    return np.clip(p, 0.005, 0.995)


def _bounds(values: list[float], name: str) -> tuple[float, float]:
    if len(values) != 2 or not 0 < values[0] <= values[1]:
        raise ConfigError(f"detector.{name} must be [low, high] with 0 < low <= high, got {values}")
    return float(values[0]), float(values[1])


class MonoGRNet(Detector):
    """Replays saved MonoGRNet detections sequence by sequence."""

    is_stand_in = False

    def __init__(self, params: MonoGRNetParams) -> None:
        self.params = params
        if not params.path:
            raise ConfigError(f"detector monogrnet: {_NOT_EMBEDDED}")
        self.folder = Path(params.path)
        if not self.folder.is_dir():
            raise InputError(self.folder, f"folder not found; {_NOT_EMBEDDED}")
        if len(params.noise_std) != 3 or min(params.noise_std) <= 0:
            raise ConfigError(f"detector.noise_std must be 3 positive numbers (heading, half length, half width), "
                              f"got {params.noise_std}")
        if not (params.along_variance > 0 and params.across_variance > 0):
            raise ConfigError("detector.along_variance and detector.across_variance must be positive")
        self.half_length_bounds = _bounds(params.half_length_bounds, "half_length_bounds")
        self.half_width_bounds = _bounds(params.half_width_bounds, "half_width_bounds")
        self.provenance = f"MonoGRNet detections from {self.folder}"
        self._frames: dict[int, RawDetections] = {}

    def start_sequence(self, info: SequenceInfo) -> None:
        """Read this sequence's per-frame files once (Cars only)."""
        self._frames = read_object_folder(self.folder, info.sequence)

    def detect(self, inputs: FrameInputs) -> Detections:
        """Detections of one frame after calibration, region of interest and size clamps."""
        raw = self._frames.get(inputs.frame)
        if raw is None or not len(raw):
            return Detections.empty(inputs.frame, SENSOR)
        p = self.params
        prob = score_to_probability(raw.score)
        bev = raw.boxes.bev
        x, y = bev[:, 0], bev[:, 1]
        keep = (prob > p.min_probability) & (x > p.min_x) & (x < p.max_x) & (np.abs(y) < p.max_abs_y)
        idx = np.flatnonzero(keep)
        n = len(idx)
        out = bev[idx].copy()
        out[:, 3] = np.clip(out[:, 3], *self.half_length_bounds)
        out[:, 4] = np.clip(out[:, 4], *self.half_width_bounds)
        covariance = np.zeros((n, 5, 5))
        covariance[:, :2, :2] = radial_covariance(np.arctan2(out[:, 1], out[:, 0]), np.sqrt(p.along_variance),
                                                  np.sqrt(p.across_variance))
        covariance[:, 2, 2], covariance[:, 3, 3], covariance[:, 4, 4] = np.square(np.asarray(p.noise_std, np.float64))
        return Detections(
            frame=inputs.frame,
            boxes=Boxes(out, raw.boxes.z[idx], raw.boxes.half_height[idx]),
            score=raw.score[idx],
            probability=prob[idx],
            covariance=covariance,
            sensor=SENSOR,
            extras={"bbox2d": raw.bbox2d[idx]},
        )


@hookimpl
def persistbench_detectors() -> list[DetectorSpec]:
    """The built-in ``monogrnet`` detector."""
    return [DetectorSpec(name="monogrnet", factory=MonoGRNet, params=MonoGRNetParams,
                         summary="saved MonoGRNet camera detections (not embedded: set detector.path), fusion model")]
