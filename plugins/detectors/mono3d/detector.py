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
  half length and half width are independent of position (the heading's std is the box's own).
* **heading** (``heading_method=aspect``, :mod:`plugins.detectors.mono3d.heading`): what a 2-D
  box honestly has. Its aspect ratio (x2 − x1)/(y2 − y1) measures the local yaw β = heading −
  bearing up to sign and front/back (about 1.1 seen end-on, 2.7 side-on; model and noise fitted on
  scenes 10–20), and a prior says how KITTI cars head (77 % along the ego lane within a few
  degrees, the rest any way). The posterior over the heading modulo π is reported as its circular
  mean in [−π/2, π/2) with its std ⊕ ``heading_std_floor``. Front/back is not guessed: the tracker
  matches a flipped heading at a fixed cost (SPEC §1.3, pdfmht ``flip_tolerance``/``flip_cost``) and
  the BEV IoU ignores it. The mirror ambiguity (φ + |β| or φ − |β|: mirror-image boxes) is left to
  the prior, which settles it for off-axis cars along the lane; for the others the posterior has two
  modes and the reported Gaussian spans them (wide std) rather than picking one. Boxes cut by the
  image border give the prior: 0 with its std. Held-out (scenes 0–9) errors by range band:
  ``python -m plugins.detectors.mono3d.calibrate --report``. ``heading_method=constant`` is the
  former measurement, 0 with ``heading_std`` (≥ π/8 keeps a car crossing at right angles inside
  the tracker's 4-σ gate). On scenes 10–20 pdfmht camera-only MOTA 26.1 (constant) → 26.6
  (aspect); with the true range (``oracle=range``) 81.1 → 81.6. Not adopted there: the posterior's
  mode instead of its mean (26.2), no std floor (25.6). Earlier, also not adopted: the most probable
  heading from the box's width under the 10–20 histogram (25.9); ``heading_std`` 0.7 or 1.2 rad
  (24.8, 24.9); a bearing-dependent heading (the 10–20 cars at bearings −0.5..−0.1 rad heading
  −0.4..−0.75 rad are scene 11's angled parking, not a property of the bearing).
* **range corrections examined on scenes 10–20 and not adopted**: near-face offsets depending on
  the heading (l·|cos β| against w·|sin β|: fitted effect ≤ 0.2 m even with the true heading, no
  gain in robust sd); the height range scaled by a linear function of the box's aspect residual
  (taller cars look narrower end-on; relative robust sd 0.3–0.4 points lower in 10–40 m, higher
  beyond 40 m, in sample); a per-frame horizon fitted to the cars in the frame (an upper bound with true depths
  leaves the ground range's robust sd 1.05, 2.47, 2.52 m at 20–30, 30–40, 40–60 m against the
  height range's 1.31, 2.51, 3.35, before any estimation error of its own). What limits the range
  is the spread of car heights (7 %): with each car's true height the height range's error would
  halve, and nothing in a 2-D box carries it.
* **oracle** (``oracle=range|range_heading``; diagnostic only, default none): boxes matched to a
  labelled Car/Van (image IoU ≥ 0.5, :func:`~plugins.detectors.mono3d.matching.match_frame`) take
  the label's true range on their own bearing, and with ``range_heading`` its heading; covariances
  stay the detector's, unmatched boxes keep their estimates. The run's provenance starts with
  :data:`ORACLE_PROVENANCE`; it shows the ceiling a better camera range or heading would reach.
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

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from framework.api import (
    Boxes,
    Calibration,
    ConfigError,
    Detections,
    Detector,
    FrameInputs,
    GroundTruth,
    InputError,
    SequenceInfo,
)
from framework.geometry.grid import GridSpec
from framework.kitti.detections import RawDetections2D, read_2d_detections
from framework.kitti.labels import read_tracking_labels
from framework.kitti.layout import default_root
from framework.lidar.ground import fit_ground
from framework.lidar.points import velodyne_to_bev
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
from plugins.detectors.mono3d.heading import (
    AspectModel,
    HeadingEstimate,
    estimate_heading,
    heading_grid,
    heading_prior,
    summarise,
)
from plugins.detectors.mono3d.matching import match_frame
from plugins.detectors.mono3d.params import Mono3DParams, check_params

SENSOR = "camera"
#: MonoGRNet's size clamps (SPEC §1.4), applied to the configured sizes.
HALF_LENGTH_BOUNDS = (1.45, 2.45)
HALF_WIDTH_BOUNDS = (0.65, 1.2)
#: Score resolution of the RRC files (6 decimals): scores are clipped to [ε, 1 − ε] before the logit.
SCORE_EPS = 1e-6
#: Provenance of a run with ``detector.oracle`` other than none.
ORACLE_PROVENANCE = "ORACLE (uses ground truth: diagnostic only)"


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


def measure(bbox2d: NDArray, calibration: Calibration, params: Mono3DParams, planes: NDArray | None = None,
            grid: GridSpec | None = None) -> CameraMeasurement:
    """BEV positions of image boxes as the detector computes them (vectorised over the boxes).

    Ground range (``planes`` with ``grid`` are per-tile lidar ground planes, else the ground is
    flat): ``centre_offset`` beyond the ground point, or ``truncated_centre_offset`` with
    ``truncated_range_std`` for boxes cut at the image bottom. Height range: boxes cut at neither
    the top nor the bottom. Then :func:`~plugins.detectors.mono3d.geometry.fuse_ranges` according
    to ``range_method``; the centre lies at the fused range on the bearing of the bottom-edge ray.
    """
    p = params
    cut = truncation(bbox2d, calibration.image_size, p.truncation_margin)
    ground = boxes_to_bev(bbox2d, calibration.P2, 0.0, planes, grid if planes is not None else None,
                          height=-p.camera_height)
    height = height_bev(bbox2d, calibration.P2, p.car_height, p.height_centre_offset)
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


def aspect_model(params: Mono3DParams) -> AspectModel:
    """The aspect-ratio model of :mod:`~plugins.detectors.mono3d.heading` with the ``aspect_*`` keys."""
    return AspectModel(params.aspect_side, params.aspect_end, params.aspect_side_near, params.aspect_end_near,
                       params.aspect_log_std, params.aspect_outlier)


def prior_std(params: Mono3DParams) -> float:
    """Std [rad] of the heading prior modulo π (the std given to boxes whose aspect is unusable)."""
    prior = heading_prior(heading_grid(), params.heading_prior_weight, params.heading_prior_std)
    return float(summarise(prior[None, :] / prior.sum()).std[0])


def heading(bbox2d: NDArray, m: CameraMeasurement, params: Mono3DParams) -> HeadingEstimate:
    """Heading [rad] and its std of measured boxes, by ``heading_method`` (module docstring).

    ``aspect``: :func:`~plugins.detectors.mono3d.heading.estimate_heading` on the box's aspect ratio,
    its bearing and its reference range (the height range where usable), boxes cut by any image
    border getting the prior; ``constant``: 0 with ``heading_std``.
    """
    n = len(m.range)
    if params.heading_method == "constant":
        return HeadingEstimate(np.zeros(n), np.full(n, params.heading_std))
    usable = ~(m.cut.bottom | m.cut.side | m.cut.top) & m.valid
    rng = np.where(np.isfinite(m.height_range), m.height_range, m.range)
    est = estimate_heading(bbox2d, m.bearing, np.where(usable, rng, 1.0), usable, aspect_model(params),
                           params.heading_prior_weight, params.heading_prior_std)
    return HeadingEstimate(est.heading, np.hypot(est.std, params.heading_std_floor))


class Mono3D(Detector):
    """RRC 2-D car detections → camera BEV measurements, sequence by sequence."""

    provenance = "mono3d from RRC 2D (stand-in for MonoGRNet; real RRC 2-D car detections)"
    is_stand_in = True
    cacheable = True  #: each frame's detections are a function of its inputs and the settings alone

    def __init__(self, params: Mono3DParams, grid: GridSpec | None = None) -> None:
        check_params(params)
        self.params = params
        self.grid = grid or GridSpec()
        self.folder = Path(params.path) if params.path else default_root() / "detections" / "rrc_2d_car"
        self.half_length = float(np.clip(params.half_length, *HALF_LENGTH_BOUNDS))
        self.half_width = float(np.clip(params.half_width, *HALF_WIDTH_BOUNDS))
        self._frames: dict[int, RawDetections2D] = {}
        self._calibration: Calibration | None = None
        self._labels: dict[int, GroundTruth] = {}
        if params.oracle != "none":
            self.provenance = f"{ORACLE_PROVENANCE}: detector.oracle={params.oracle}; {type(self).provenance}"
            self.label_folder = (Path(params.label_path) if params.label_path
                                 else default_root() / "training" / "label_02")

    def probability_cutoffs(self) -> dict[str, tuple[float, str | None]]:
        """``min_probability`` is one more row-wise condition of the final mask (:meth:`detect`)."""
        return {"min_probability": (self.params.min_probability, None)}

    def start_sequence(self, info: SequenceInfo) -> None:
        """Read this sequence's 2-D detection file and keep its calibration (P2, velodyne → BEV)."""
        if not self.folder.is_dir():
            raise InputError(self.folder, "2-D detection folder not found (set detector.path=<folder of NNNN.txt "
                                          "files: frame,x1,y1,x2,y2,score>)")
        self._frames = read_2d_detections(self.folder / f"{info.sequence:04d}.txt", score_range=(0.0, 1.0))
        self._calibration = info.calibration
        if self.params.oracle != "none":
            path = self.label_folder / f"{info.sequence:04d}.txt"
            if not path.is_file():
                raise InputError(path, "detector.oracle needs the sequence's labels (set detector.label_path=<folder "
                                       "of label_02 NNNN.txt files> or detector.oracle=none)")
            self._labels = read_tracking_labels(path)

    def _oracle(self, frame: int, raw: RawDetections2D, m: CameraMeasurement, est: HeadingEstimate
                ) -> tuple[CameraMeasurement, HeadingEstimate]:
        """``detector.oracle``: matched boxes take the label's true range (on their bearing) and heading."""
        match, _ = match_frame(raw.bbox2d, raw.score, self._labels.get(frame))
        hit = (match >= 0) & m.valid
        if not hit.any():
            return m, est
        gt = self._labels[frame].boxes.bev[match[hit]]
        rng = m.range.copy()
        rng[hit] = np.hypot(gt[:, 0], gt[:, 1])
        xy = np.column_stack([rng * np.cos(m.bearing), rng * np.sin(m.bearing)])
        m = dataclasses.replace(m, xy=xy, range=rng)
        if self.params.oracle == "range_heading":
            h = est.heading.copy()
            h[hit] = gt[:, 2]
            est = HeadingEstimate(h, est.std)
        return m, est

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
        measured = measure(raw.bbox2d, self._calibration, p, planes, self.grid)
        est = heading(raw.bbox2d, measured, p)
        m = measured
        if p.oracle != "none":  # values only: the noise below stays that of the estimates
            m, est = self._oracle(inputs.frame, raw, measured, est)
        prob = score_to_probability(raw.score, p)
        x, y = m.xy[:, 0], m.xy[:, 1]
        with np.errstate(invalid="ignore"):  # NaN positions of invalid rays compare False
            keep = m.valid & (prob > p.min_probability) & (x > p.min_x) & (x < p.max_x) & (np.abs(y) < p.max_abs_y)
        idx = np.flatnonzero(keep)
        n = len(idx)
        across = lateral_std(measured.range[idx], m.cut.bottom[idx] | m.cut.side[idx], p)
        covariance = np.zeros((n, 5, 5))
        covariance[:, :2, :2] = radial_covariance(m.bearing[idx], m.range_std[idx], across)
        covariance[:, 2, 2] = est.std[idx] ** 2
        covariance[:, 3, 3] = p.half_length_std**2
        covariance[:, 4, 4] = p.half_width_std**2
        bev = np.column_stack([x[idx], y[idx], est.heading[idx], np.full(n, self.half_length),
                               np.full(n, self.half_width)])
        half_height = np.full(n, p.half_height)
        return Detections(
            frame=inputs.frame,
            boxes=Boxes(bev, m.bottom[idx, 2] + half_height, half_height),
            score=raw.score[idx],
            probability=prob[idx],
            covariance=covariance,
            sensor=SENSOR,
            extras={"bbox2d": raw.bbox2d[idx]},
        )
