"""Detector ``mono3d``: real RRC 2-D car detections lifted to BEV measurements (stand-in for MonoGRNet).

Why a stand-in: the paper's fused tracker consumes MonoGRNet, a monocular 3-D detector whose
outputs are not public (``detector=monogrnet`` reads them if you have them). What is embedded are
real RRC *2-D* car detections on every tracking sequence. A 2-D box plus the calibrated camera and
the ground gives what matters to the tracker about a monocular detector: an accurate bearing, a
poor range, and a score (:mod:`plugins.detectors.mono3d.geometry`).

Per frame (vectorised over the boxes):

* **position**: two ranges along the ray through the bottom-edge centre
  (:mod:`plugins.detectors.mono3d.geometry`). *Ground*: that ray ∩ ground → near face, the centre
  ``centre_offset`` farther along the line of sight; ground flat z = −``camera_height``, or the
  per-tile lidar planes (:func:`framework.lidar.ground.fit_ground`) when ``ground`` is ``lidar``,
  or ``auto`` and the frame has lidar. *Height*: depth f_y·``car_height``/(y2 − y1), the centre
  ``height_centre_offset`` farther; only for boxes whose top and bottom edges are inside the
  image. ``range_method=fused`` (default) combines them by inverse variance and uses the height
  range alone where they disagree beyond ``fusion_gate`` standard deviations
  (:func:`~plugins.detectors.mono3d.geometry.fuse_ranges`); ``ground`` and ``height`` use one
  (``height`` falls back to the ground range for boxes without a usable height). A box whose
  bottom edge lies above the horizon (a climbing road) has no ground range but still a height
  range, so the fused detector keeps it.
* **noise**: a full 5×5 covariance. Its x-y block is radial (SPEC §1.3's MonoGRNet model is
  radial too, 4 m² along and 0.4 m² across; ours varies with range because a 2-D box's range
  error does). Each range has a std √(floor² + (ratio·r)² + (quadratic·r²)²) (``range_std_*``
  for the ground, ``height_std_*`` for the height), both evaluated at the same reference range
  (the height range where it exists: it is the stable one); the std along the line of sight is
  the fused std (or the std of the range used alone). The ground fit comes out nearly pure
  quadratic (a row error δv gives a depth error r²·δv/(f·h); slopes act alike), the height fit
  mostly proportional (car-height spread). Across the line of sight: lateral_std +
  bearing_std·r. Boxes cut by the image border get their own constant noise: a bottom cut hides
  where the car meets the road (nearly every car within ~6 m) and the height, so the range is
  the ground range as an upper bound (``truncated_centre_offset``, ``truncated_range_std``); a
  side cut shifts the box centre, so the bearing is biased (``truncated_lateral_std``). Heading,
  half length and half width are independent of position.
* **heading** is unknown from a 2-D box, so the measurement says 0 (along the ego lane) with a
  wide ``heading_std``. Why 0 and not "no heading": KITTI cars are mostly aligned with the ego
  lane (on scenes 10–20, 86 % of matched cars head within 0.3 rad of 0 or π), and the tracker's
  flip handling (SPEC §1.3: a heading off by ≈ π costs a fixed penalty, not a miss) covers
  oncoming and parked-reversed cars. ``heading_std`` ≥ π/8 keeps a car crossing at right angles
  inside the tracker's 4-σ gate. Tried on scenes 10–20 and not adopted (pdfmht MOTA there 26.1
  as shipped): a heading from the box's width (the projected footprint's width against the box's,
  most probable under the 10–20 heading histogram): 25.9; ``heading_std`` 0.7 or 1.2 rad: 24.8,
  24.9. A bearing-dependent heading is no better: the 10–20 cars at bearings −0.5..−0.1 rad that
  head −0.4..−0.75 rad are scene 11's angled parking, not a property of the bearing.
* **size**: the mean labelled car (half length/width/height) with its spread, clamped to
  MonoGRNet's bounds (SPEC §1.4: half length [1.45, 2.45], half width [0.65, 1.2]).
* **probability**: p = sigmoid(a·logit(score) + b), capped at ``max_probability``; keep
  p > ``min_probability`` and −3 < x < 57 m, |y| < 48 m (the paper's sensors' region).

Every fitted default below comes from ``python -m plugins.detectors.mono3d.calibrate`` (tracking
scenes 10–20 only; the evaluated scenes 0–9 are never used), and a test refits them. With lidar
ground planes the same ground std applies: the tracking tree embeds no lidar to fit a
lidar-ground std on, so the fused range leans on the height range as it does on flat ground
(``range_method=ground`` trusts the planes alone).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from framework.errors import ConfigError, InputError
from framework.interfaces import Detector
from framework.kitti.detections import RawDetections2D, read_2d_detections
from framework.kitti.layout import default_root
from framework.lidar.ground import fit_ground
from framework.lidar.points import velodyne_to_bev
from framework.types import Boxes, Calibration, Detections, FrameInputs, SequenceInfo
from framework.validation import param
from plugins.detectors.mono3d.geometry import (
    SOURCE_NONE,
    Truncation,
    boxes_to_bev,
    fuse_ranges,
    height_bev,
    radial_covariance,
    range_std,
    truncation,
)
from plugins.trackers.pdfmht.grid import GridSpec

SENSOR = "camera"
#: MonoGRNet's size clamps (SPEC §1.4), applied to the configured sizes.
HALF_LENGTH_BOUNDS = (1.45, 2.45)
HALF_WIDTH_BOUNDS = (0.65, 1.2)
#: Score resolution of the RRC files (6 decimals): scores are clipped to [ε, 1 − ε] before the logit.
SCORE_EPS = 1e-6
GROUND_CHOICES = ("flat", "lidar", "auto")
RANGE_METHODS = ("fused", "ground", "height")


@dataclass
class Mono3DParams:
    """Config keys ``detector.*`` of ``mono3d``.

    Fitted by ``python -m plugins.detectors.mono3d.calibrate`` on tracking scenes 10–20 (flat
    ground, RRC boxes matched to labelled Car/Van boxes at image IoU ≥ 0.5); rounded values.
    """

    #: folder of NNNN.txt RRC files; empty = <embedded dataset root>/detections/rrc_2d_car
    path: str = param("", path=True)
    #: flat | lidar | auto (lidar planes when the frame has lidar, else flat)
    ground: str = param("auto", choices=GROUND_CHOICES)
    range_method: str = param("fused", choices=RANGE_METHODS)  #: fused | ground | height (module docstring)
    #: |r_g − r_h| beyond this many σ of the difference: height range alone (not fitted)
    fusion_gate: float = param(3.0, gt=0)
    camera_height: float = param(1.65, gt=0)  #: flat ground lies this far below the camera [m]
    #: a box within this many px of the image border is "cut" (geometry.truncation)
    truncation_margin: float = param(6.0, ge=0)
    # --- fitted: the values printed by `python -m plugins.detectors.mono3d.calibrate` (scenes 10-20 only),
    # rounded; tests/detectors/test_mono3d.py refits them and checks these defaults. ---
    probability_slope: float = param(0.596, gt=0)  #: p = sigmoid(slope·logit(score) + intercept)
    probability_intercept: float = param(1.441)
    car_height: float = param(1.504, gt=0)  #: effective car height H of the height range Z = f_y·H/(y2 − y1) [m]
    height_centre_offset: float = param(2.47)  #: car centre beyond the height range's near-face point [m]
    height_std_floor: float = param(0.261, ge=0)  #: height range std = √(floor² + (ratio·r)² + (quadratic·r²)²) [m]
    height_std_ratio: float = param(0.0564, ge=0)
    height_std_quadratic: float = param(0.00066, ge=0)  #: [1/m]
    centre_offset: float = param(0.96)  #: car centre beyond the bottom-edge ground point, along the line of sight [m]
    #: ground range std, the same form [m] (floor and ratio fit to 0: pure r²)
    range_std_floor: float = param(0.0, ge=0)
    range_std_ratio: float = param(0.0, ge=0)
    range_std_quadratic: float = param(0.00713, ge=0)  #: [1/m]
    lateral_std: float = param(0.121, gt=0)  #: std across the line of sight = lateral_std + bearing_std·range [m]
    bearing_std: float = param(0.0, ge=0)  #: [rad]
    #: boxes cut at the image bottom: offset [m] (every car weighted once) ...
    truncated_centre_offset: float = param(-0.17)
    truncated_range_std: float = param(1.91, gt=0)  #: ... and constant std along the line of sight [m]
    truncated_lateral_std: float = param(0.68, gt=0)  #: boxes cut at any image edge: constant std across [m]
    heading_std: float = param(0.3927, gt=0)  #: measurement heading is 0; std [rad] (≥ π/8, see module docstring)
    half_length: float = param(1.93, gt=0)  #: measured half length [m] (clamped to [1.45, 2.45])
    half_length_std: float = param(0.20, gt=0)
    half_width: float = param(0.82, gt=0)  #: measured half width [m] (clamped to [0.65, 1.2])
    half_width_std: float = param(0.053, gt=0)
    half_height: float = param(0.76, ge=0)  #: box half height [m]; the box stands on the ground
    # --- region and probability cut (as the paper's sensors) ---
    max_probability: float = param(0.99, gt=0, le=1)
    min_probability: float = param(0.03, ge=0, lt=1)  #: keep p > this
    min_x: float = param(-3.0)  #: region of interest, m: min_x < x < max_x, |y| < max_abs_y
    max_x: float = param(57.0)
    max_abs_y: float = param(48.0, ge=0)


def logit_feature(score: NDArray) -> NDArray[np.float64]:
    """logit(score) with the score clipped to [ε, 1 − ε] (RRC reports exact 1.0)."""
    s = np.clip(np.asarray(score, np.float64), SCORE_EPS, 1.0 - SCORE_EPS)
    return np.log(s) - np.log1p(-s)


def score_to_probability(score: NDArray, params: Mono3DParams) -> NDArray[np.float64]:
    """p = min(sigmoid(slope·logit(score) + intercept), max_probability): monotone for slope > 0."""
    z = params.probability_slope * logit_feature(score) + params.probability_intercept
    return np.minimum(1.0 / (1.0 + np.exp(-z)), params.max_probability)


@dataclass(frozen=True, slots=True)
class CameraMeasurement:
    """Row-aligned BEV measurements of one frame's image boxes, as :func:`measure` computes them.

    Attributes
    ----------
    xy
        ``(N, 2)`` estimated car centre [m] (NaN where ``valid`` is False).
    bottom
        ``(N, 3)`` ground point under the near face [m]: the ground intersection where there is
        one, else the height range's near-face point on the same ray.
    range, bearing, range_std
        ``(N,)`` distance [m] and bearing [rad] of the centre from the BEV origin, and the std of the
        distance [m] (the fused std, or that of the range used alone).
    ground_range, height_range
        ``(N,)`` the two centre ranges [m] before fusion (NaN where unusable; the ground range of a
        box cut at the bottom carries ``truncated_centre_offset``).
    source
        ``(N,)`` int8 :data:`~plugins.detectors.mono3d.geometry.SOURCE_NAMES` code of the range used.
    cut
        :class:`~plugins.detectors.mono3d.geometry.Truncation` flags.
    """

    xy: NDArray[np.float64]
    bottom: NDArray[np.float64]
    range: NDArray[np.float64]
    bearing: NDArray[np.float64]
    range_std: NDArray[np.float64]
    ground_range: NDArray[np.float64]
    height_range: NDArray[np.float64]
    source: NDArray[np.int8]
    cut: Truncation

    @property
    def valid(self) -> NDArray[np.bool_]:
        """Rows with a range (ground, height or both)."""
        return self.source != SOURCE_NONE


def ground_std(rng: NDArray, params: Mono3DParams) -> NDArray[np.float64]:
    """Std [m] of the (uncut) ground range at reference range ``rng``."""
    return range_std(rng, params.range_std_floor, params.range_std_ratio, params.range_std_quadratic)


def height_std(rng: NDArray, params: Mono3DParams) -> NDArray[np.float64]:
    """Std [m] of the height range at reference range ``rng``."""
    return range_std(rng, params.height_std_floor, params.height_std_ratio, params.height_std_quadratic)


def reference_range(ground_range: NDArray, height_range: NDArray, height_ok: NDArray) -> NDArray[np.float64]:
    """The range both noise models are evaluated at: the height range where usable, else the ground's.

    Why one shared range: evaluating each std at its own range would overweight a ground range that
    is too short (its std shrinks as r²) exactly when it is wrong; the height range has no such
    failure (module docstring).
    """
    return np.where(height_ok, height_range, ground_range)


def lateral_std(rng: NDArray, cut: NDArray, params: Mono3DParams) -> NDArray[np.float64]:
    """Std [m] across the line of sight: lateral_std + bearing_std·r, or truncated_lateral_std for ``cut`` rows."""
    r = np.asarray(rng, np.float64)
    return np.where(cut, params.truncated_lateral_std, params.lateral_std + params.bearing_std * r)


def measure(box2d: NDArray, calibration: Calibration, params: Mono3DParams, planes: NDArray | None = None,
            grid: GridSpec | None = None) -> CameraMeasurement:
    """BEV positions of image boxes as the detector computes them (vectorised over the boxes).

    Ground range (``planes`` with ``grid`` are per-tile lidar ground planes, else the ground is
    flat): ``centre_offset`` beyond the ground point, or ``truncated_centre_offset`` with
    ``truncated_range_std`` for boxes cut at the image bottom. Height range: boxes cut at neither
    the top nor the bottom. Then :func:`~plugins.detectors.mono3d.geometry.fuse_ranges` according
    to ``range_method``; the centre lies at the fused range on the bearing of the bottom-edge ray.
    """
    p = params
    cut = truncation(box2d, calibration.image_size, p.truncation_margin)
    ground = boxes_to_bev(box2d, calibration.P2, 0.0, planes, grid if planes is not None else None,
                          height=-p.camera_height)
    height = height_bev(box2d, calibration.P2, p.car_height, p.height_centre_offset)
    ground_ok = ground.valid.copy()
    height_ok = height.valid & ~cut.bottom & ~cut.top
    if p.range_method == "ground":
        height_ok[:] = False
    elif p.range_method == "height":
        ground_ok &= ~height_ok
    r_ground = ground.range + np.where(cut.bottom, p.truncated_centre_offset, p.centre_offset)
    r_height = np.where(height_ok, height.range, np.nan)
    r_ref = reference_range(r_ground, r_height, height_ok)
    s_ground = np.where(cut.bottom, p.truncated_range_std, ground_std(r_ref, p))
    fused = fuse_ranges(r_ground, s_ground, ground_ok, r_height, height_std(r_ref, p), height_ok, p.fusion_gate)
    bearing = np.where(ground.valid, ground.bearing, height.bearing)
    bottom = np.where(ground.valid[:, None], ground.bottom, height.bottom)
    xy = np.column_stack([fused.range * np.cos(bearing), fused.range * np.sin(bearing)])
    return CameraMeasurement(xy, bottom, fused.range, bearing, fused.std, np.where(ground_ok, r_ground, np.nan),
                             r_height, fused.source, cut)


def _check(params: Mono3DParams) -> None:
    if params.ground not in GROUND_CHOICES:
        raise ConfigError(f"detector.ground must be one of {', '.join(GROUND_CHOICES)}; got {params.ground!r}")
    if params.range_method not in RANGE_METHODS:
        raise ConfigError(f"detector.range_method must be one of {', '.join(RANGE_METHODS)}; "
                          f"got {params.range_method!r}")
    positive = ("lateral_std", "truncated_range_std", "truncated_lateral_std", "heading_std", "half_length_std",
                "half_width_std", "camera_height", "probability_slope", "car_height", "fusion_gate")
    bad = [name for name in positive if not getattr(params, name) > 0]
    bad += [name for name in ("range_std_floor", "range_std_ratio", "range_std_quadratic", "height_std_floor",
                              "height_std_ratio", "height_std_quadratic", "bearing_std", "half_height",
                              "truncation_margin") if not getattr(params, name) >= 0]
    if bad:
        raise ConfigError(f"detector mono3d: {', '.join(bad)} must be positive (floors, ratios, heights and "
                          "margins non-negative)")
    for kind in ("range", "height"):
        terms = [f"{kind}_std_{t}" for t in ("floor", "ratio", "quadratic")]
        if not any(getattr(params, t) > 0 for t in terms):
            raise ConfigError(f"detector mono3d: {', '.join(terms)} are all 0")


class Mono3D(Detector):
    """RRC 2-D car detections → camera BEV measurements, sequence by sequence."""

    provenance = "mono3d from RRC 2D (stand-in for MonoGRNet; real RRC 2-D car detections)"
    is_stand_in = True

    def __init__(self, params: Mono3DParams, grid: GridSpec | None = None) -> None:
        _check(params)
        self.params = params
        self.grid = grid or GridSpec()
        self.folder = Path(params.path) if params.path else default_root() / "detections" / "rrc_2d_car"
        self.half_length = float(np.clip(params.half_length, *HALF_LENGTH_BOUNDS))
        self.half_width = float(np.clip(params.half_width, *HALF_WIDTH_BOUNDS))
        self._frames: dict[int, RawDetections2D] = {}
        self._calibration: Calibration | None = None

    def start_sequence(self, info: SequenceInfo) -> None:
        """Read this sequence's 2-D detection file and keep its calibration (P2, velodyne → BEV)."""
        if not self.folder.is_dir():
            raise InputError(self.folder, "2-D detection folder not found (set detector.path=<folder of NNNN.txt "
                                          "files: frame,x1,y1,x2,y2,score>)")
        self._frames = read_2d_detections(self.folder / f"{info.sequence:04d}.txt", score_range=(0.0, 1.0))
        self._calibration = info.calibration

    def _ground_planes(self, inputs: FrameInputs) -> NDArray[np.float64] | None:
        """Per-tile lidar ground planes, or None for flat ground (see ``Mono3DParams.ground``)."""
        mode = self.params.ground
        if mode == "flat" or (mode == "auto" and inputs.lidar is None):
            return None
        if inputs.lidar is None:
            raise ConfigError("detector mono3d with ground=lidar needs lidar: set dataset.lidar=real or simulated, "
                              "or detector.ground=auto/flat")
        points = velodyne_to_bev(inputs.lidar, self._calibration)
        return fit_ground(points, self.grid)

    def detect(self, inputs: FrameInputs) -> Detections:
        """Camera measurements of one frame (empty when the file has no row for it)."""
        if self._calibration is None:
            raise ConfigError("detector mono3d: no calibration (start_sequence was not called)")
        raw = self._frames.get(inputs.frame)
        if raw is None or not len(raw):
            return Detections.empty(inputs.frame, SENSOR)
        p = self.params
        planes = self._ground_planes(inputs)
        m = measure(raw.bbox2d, self._calibration, p, planes, self.grid)
        prob = score_to_probability(raw.score, p)
        x, y = m.xy[:, 0], m.xy[:, 1]
        with np.errstate(invalid="ignore"):  # NaN positions of invalid rays compare False
            keep = m.valid & (prob > p.min_probability) & (x > p.min_x) & (x < p.max_x) & (np.abs(y) < p.max_abs_y)
        idx = np.flatnonzero(keep)
        n = len(idx)
        across = lateral_std(m.range[idx], m.cut.bottom[idx] | m.cut.side[idx], p)
        covariance = np.zeros((n, 5, 5))
        covariance[:, :2, :2] = radial_covariance(m.bearing[idx], m.range_std[idx], across)
        covariance[:, 2, 2] = p.heading_std**2
        covariance[:, 3, 3] = p.half_length_std**2
        covariance[:, 4, 4] = p.half_width_std**2
        bev = np.column_stack([x[idx], y[idx], np.zeros(n), np.full(n, self.half_length), np.full(n, self.half_width)])
        half_height = np.full(n, p.half_height)
        return Detections(
            frame=inputs.frame,
            boxes=Boxes(bev, m.bottom[idx, 2] + half_height, half_height),
            score=raw.score[idx],
            probability=prob[idx],
            covariance=covariance,
            sensor=SENSOR,
            extras={"box2d": raw.bbox2d[idx]},
        )
