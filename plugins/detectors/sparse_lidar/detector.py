"""The ``sparse_lidar`` detector: six lasers of the HDL-64E segmented into car measurements (SPEC §5.2).

Why this detector: the paper's fusion experiment pairs a monocular camera detector with a *sparse*
lidar, 6 of the 64 KITTI lasers (rings 1, 6, 11, 16, 21, 26; ring 0 is the highest laser), to model
a cheap sensor. With so few lines no learned model is used: each laser's returns are segmented
(:mod:`.segment`) and each segment becomes a full box (position, heading, size; Gaussian from the
visibility bounds and a car-size prior) or a position-only *fragment* (:mod:`.rectangle`,
:mod:`.bounds`, :mod:`.measurement`). Lidar segments carry no confidence, so every row gets
``probability`` (0.5): the fusion tracker takes genuity from the camera alone (SPEC §5.5) and uses
these as location evidence.

Output contract (the fusion tracker relies on it): :meth:`SparseLidar.detect` returns one batch per
configured ring, in the order of ``rings``, ``sensor = "laser<ring>"``, each with
``extras["fragment"]`` (True = position-only). Box rows: (x, y, heading, half length, half width)
and their 5×5 covariance; heading is an *axis*, reported in [−π/2, π/2) (one laser cannot tell
front from back); z = ground + 0.85 m, half height 0.85 m. Fragment rows: (x, y, 0, 2.0, 0.9) with
a diagonal covariance whose heading, half length and half width variances are
:data:`FRAGMENT_UNOBSERVED_VARIANCE` (unobserved).

Choices and why (the geometric ones are in :mod:`.segment`, :mod:`.rectangle` and :mod:`.bounds`):

* **Ground planes from the whole sweep** (:func:`framework.lidar.ground.fit_ground`), as the
  authors did (their ``ground`` input is the presaved 64-laser fit). Six lasers leave too few
  ground returns per 6 m supertile for that fit; a real 6-laser system would need its own ground
  estimate. It is also the slowest step (~4–8 ms of a frame); see :attr:`SparseLidar.timings`.
* **Rings from the file order** (:func:`framework.lidar.points.laser_rings`), valid for real and
  simulated sweeps (both are written laser by laser).
* **Field of view** from the calibration: half-angle atan(width/2 / f) of camera 2 (P2's focal
  length, 1242 px), plus 0.1 rad, plus 2 m laterally (SPEC §5.2 step 1).
* **Fragment position variance** (ours; SPEC gives none), both axes:
  max(``fragment_position_std_min``², extent²/12) + ``fragment_body_std``², with the segment's
  largest seen extent. The first term is where on the segment the return came from. The second
  is where the car's centre is relative to the piece of its outline the laser caught: the piece
  can be anywhere on the car, so we use the spread of a point uniform over the mean mold box, per
  axis (ℓ² + w²)/6 with ℓ, w the mold's mean half length and half width, which gives σ ≈ 0.97 m. On
  simulated frames of scenes 0–9 (every 25th frame, 620 fragments within 3 m of a car), the
  car centre lies 0.47 ± 0.85 m behind the fragment (radially) and 0.07 ± 0.84 m to the side,
  so the floor alone (0.3 m) would overstate a fragment's precision about threefold.
  ``detector.fragment_body_std=0`` gives the plain extent rule.
* **Heading standard deviation** 0.1 rad (ours; the code set the heading variance to 0, which
  leaves the covariance singular): matched boxes on the simulated frames err by a median 0.009 rad
  (80th percentile 0.037), the three boxes within 3 m of a labelled car on the real frames by
  0.03, 0.11 and 0.16 rad.

Known limitation (inherent to SPEC §5.2, not corrected): a ring that passes over the bonnet hits
the windscreen or roof edge, so the "visible face" lies 1–2 m inside the car and a box from it
is offset by that much with a mold-sized variance (real frame 3, ring 11: 2.2 m off, σ 0.4 m).

Speed (one core, ``NUMBA_NUM_THREADS=1``): the six rings take ~2.4 ms per real sweep (median over
the six object frames; ~2.0 ms simulated); the whole :meth:`SparseLidar.detect` takes 7–12 ms,
of which the 64-laser ground fit is 4–7 ms and BEV transform plus ring split 1–2 ms.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from framework.api import (
    RECT_TO_BEV,
    Boxes,
    Calibration,
    ConfigError,
    Detections,
    Detector,
    FrameInputs,
    SequenceInfo,
    param,
)
from framework.geometry.grid import GridSpec
from framework.lidar.ground import fit_ground
from framework.lidar.points import N_RINGS, laser_rings, velodyne_to_bev
from plugins.detectors.sparse_lidar.bounds import MAX_UNSEEN, ground_hit_table
from plugins.detectors.sparse_lidar.measurement import measure_segments
from plugins.detectors.sparse_lidar.rectangle import MIN_EDGE
from plugins.detectors.sparse_lidar.segment import (
    CONCAVE_SPLIT,
    FOV_MARGIN,
    FOV_MARGIN_ANGLE,
    GROUND_MAX_HEIGHT,
    MAX_MEAN_HEIGHT,
    MIN_POINT_HEIGHT,
    MIN_SEGMENT_POINTS,
    SEGMENT_GAP,
    classify_segments,
    ground_elevations,
    ring_profile,
    segment_ring,
)

#: The paper's six lasers (SPEC §5.1: the commented ``lasers2use`` of ``track2.py``), ring 0 highest.
PAPER_RINGS = (1, 6, 11, 16, 21, 26)
#: Variance given to the heading, half length and half width of a fragment: "unobserved" for the tracker.
FRAGMENT_UNOBSERVED_VARIANCE = 1e4
#: Nominal box reported for a fragment (a typical car; its size is unobserved anyway).
FRAGMENT_HALF_LENGTH, FRAGMENT_HALF_WIDTH = 2.0, 0.9
#: Car half height [m]: box centre 0.85 m above the ground (SPEC §5.2 mold height 1.25–2.0 m, unused
#: by the segmentation; 1.7 m is the VoxelJones box height).
CAR_HALF_HEIGHT = 0.85


@dataclass
class SparseLidarParams:
    """Config keys ``detector.*`` of ``sparse_lidar`` (SPEC §5.2; every default cites its source)."""

    #: lasers used, 0 = highest
    rings: list[int] = param(list(PAPER_RINGS), ge=0, lt=N_RINGS, min_length=1)
    segment_gap: float = param(SEGMENT_GAP, gt=0)  #: [m] paper 0.4 (authors' code 0.45)
    min_segment_points: int = param(MIN_SEGMENT_POINTS, ge=2, le=1000)  #: fewest returns per segment
    concave_split: float = param(CONCAVE_SPLIT, gt=0)  #: [m] split depth behind the chord
    fov_margin_angle: float = param(FOV_MARGIN_ANGLE, ge=0, le=0.8)  #: [rad] added to the image half-angle
    fov_margin: float = param(FOV_MARGIN, ge=0)  #: [m] lateral margin of the view test
    min_point_height: float = param(MIN_POINT_HEIGHT)  #: [m] returns lower above ground are dropped
    ground_max_height: float = param(GROUND_MAX_HEIGHT)  #: [m] segment below this everywhere = ground
    max_mean_height: float = param(MAX_MEAN_HEIGHT)  #: [m] segments with a higher mean are not cars
    min_edge: float = param(MIN_EDGE, gt=0)  #: [m] smallest rectangle edge
    #: [m] mold length range
    car_length: list[float] = param([2.95, 4.9], gt=0, length=2)
    #: [m] mold width range
    car_width: list[float] = param([1.35, 1.9], gt=0, length=2)
    mold_max_factor: float = param(1.2, gt=0)  #: the mold's maxima are multiplied by this
    min_box_length: float = param(1.0, ge=0)  #: [m] largest seen extent needed for a box (mindetectedlength4box)
    max_unseen: float = param(MAX_UNSEEN, ge=0)  #: [m] unbounded sides end this far beyond the seen edge
    fragment_min_extent: float = param(0.4, ge=0)  #: [m] smaller segments give no fragment
    fragment_min_separation: float = param(0.4, ge=0)  #: [m] a fragment this close to the previous one is skipped
    fragment_position_std_min: float = param(0.3, gt=0)  #: [m] floor of a fragment's position standard deviation
    #: [m] car centre vs fragment spread; None = from the mold (≈0.97)
    fragment_body_std: float | None = param(None, ge=0)
    heading_std: float = param(0.1, gt=0)  #: [rad] box heading standard deviation (ours, see the module doc)
    probability: float = param(0.5, ge=0, le=1)  #: score and probability of every row (lidar segments carry no score)


class SparseLidar(Detector):
    """Segmentation of a few lidar rings into box and fragment measurements, one batch per ring."""

    is_stand_in = False
    cacheable = True  #: each frame's detections are a function of its inputs and the settings alone

    def __init__(self, params: SparseLidarParams, grid: GridSpec | None = None) -> None:
        self.params = params
        rings = [int(r) for r in params.rings]
        if not rings or any(r < 0 or r >= N_RINGS for r in rings) or len(set(rings)) != len(rings):
            raise ConfigError(f"detector.rings must be distinct ring indices in 0..{N_RINGS - 1}, got {params.rings}")
        if len(params.car_length) != 2 or len(params.car_width) != 2 or not (
                0 < params.car_length[0] < params.car_length[1] and 0 < params.car_width[0] < params.car_width[1]):
            raise ConfigError(f"detector.car_length / car_width must be [min, max] with 0 < min < max, got "
                              f"{params.car_length} / {params.car_width}")
        if not 0.0 <= params.probability <= 1.0:
            raise ConfigError(f"detector.probability must lie in [0, 1], got {params.probability}")
        if params.segment_gap <= 0 or params.min_segment_points < 2 or params.heading_std <= 0:
            raise ConfigError("detector.segment_gap and heading_std must be positive and min_segment_points ≥ 2")
        self.rings = rings
        self.grid = grid or GridSpec()
        f = params.mold_max_factor
        self._len_half = np.array([params.car_length[0] / 2, params.car_length[1] / 2 * f])
        self._wid_half = np.array([params.car_width[0] / 2, params.car_width[1] / 2 * f])
        if params.fragment_body_std is None:
            mean_l, mean_w = self._len_half.mean(), self._wid_half.mean()
            self.fragment_body_var = float(mean_l**2 + mean_w**2) / 6.0
        elif params.fragment_body_std >= 0:
            self.fragment_body_var = float(params.fragment_body_std) ** 2
        else:
            raise ConfigError(f"detector.fragment_body_std must be ≥ 0 or null, got {params.fragment_body_std}")
        self._calibration: Calibration | None = None
        self._sensor = np.zeros(3)
        self._tan_view = 1.0
        joined = ", ".join(map(str, rings))
        self.provenance = f"{len(rings)}-laser segmentation (rings {joined}) of the lidar sweep"
        #: Seconds spent in the last :meth:`detect`: "prepare" (BEV + rings), "ground", "rings", "total".
        self.timings: dict[str, float] = {}

    def start_sequence(self, info: SequenceInfo) -> None:
        """Keep the sequence's calibration (velodyne → BEV, camera field of view)."""
        self.set_calibration(info.calibration)

    def set_calibration(self, calibration: Calibration) -> None:
        """Use ``calibration`` without a :class:`SequenceInfo` (object frames have one per frame)."""
        self._calibration = calibration
        to_bev = RECT_TO_BEV @ calibration.velo_to_rect
        self._sensor = np.ascontiguousarray(to_bev[:3, 3], dtype=np.float64)  # velodyne origin in BEV
        half_angle = math.atan(0.5 * calibration.image_size[0] / calibration.P2[0, 0])
        self._tan_view = math.tan(half_angle + self.params.fov_margin_angle)

    def detect(self, inputs: FrameInputs) -> list[Detections]:
        """One batch per configured ring (order of ``rings``), see the module doc.

        Raises
        ------
        ConfigError
            No lidar in ``inputs``, or no calibration (call ``start_sequence`` first).
        """
        if inputs.lidar is None:
            raise ConfigError("detector sparse_lidar needs lidar: set dataset.lidar=real or simulated")
        if self._calibration is None:
            raise ConfigError("detector sparse_lidar: no calibration (start_sequence was not called)")
        t0 = time.perf_counter()
        points = velodyne_to_bev(inputs.lidar, self._calibration)
        rings = laser_rings(inputs.lidar)
        t1 = time.perf_counter()
        planes = fit_ground(points, self.grid)
        t2 = time.perf_counter()
        batches = [self.detect_ring(points[index], planes, ring, inputs.frame)
                   for ring, index in zip(self.rings, _ring_selections(rings, self.rings), strict=True)]
        t3 = time.perf_counter()
        self.timings = {"prepare": t1 - t0, "ground": t2 - t1, "rings": t3 - t2, "total": t3 - t0}
        return batches

    def detect_ring(self, points_bev: NDArray, planes: NDArray, ring: int, frame: int = 0) -> Detections:
        """The batch of one ring from its points ``(m, ≥3)`` in the BEV frame and the ground ``planes``.

        Public so that tests and studies can feed one synthetic ring; :meth:`detect` calls it per ring.
        """
        if self._calibration is None:
            raise ConfigError("detector sparse_lidar: no calibration (start_sequence was not called)")
        p = self.params
        sensor = f"laser{ring}"
        prof = ring_profile(points_bev, self._sensor, self._tan_view, planes, self.grid, p.fov_margin,
                            p.min_point_height)
        if len(prof) < p.min_segment_points:
            return _empty(frame, sensor)
        member, first, last = segment_ring(prof.xy, p.segment_gap, p.min_segment_points, p.concave_split)
        _, keep = classify_segments(prof, member, first, self._sensor, planes, self.grid, p.ground_max_height,
                                    p.max_mean_height)
        if not keep.any():
            return _empty(frame, sensor)
        g = self.grid
        planes = np.ascontiguousarray(planes, dtype=np.float64)
        hits = ground_hit_table(planes, g.x0, g.y0, g.tile, self._sensor, prof.tan_elevation)
        bev, cov, frag, _ = measure_segments(
            prof.xy, prof.bearing, prof.distance, member, first, last, keep, hits, p.segment_gap, p.min_edge,
            self._len_half, self._wid_half, p.min_box_length, p.fragment_min_extent, p.fragment_min_separation,
            p.fragment_position_std_min, self.fragment_body_var, p.heading_std, FRAGMENT_UNOBSERVED_VARIANCE,
            p.max_unseen)
        if len(bev) == 0:
            return _empty(frame, sensor)
        bev[:, :2] += self._sensor[:2]
        bev[frag, 2] = 0.0
        bev[frag, 3] = FRAGMENT_HALF_LENGTH
        bev[frag, 4] = FRAGMENT_HALF_WIDTH
        z = ground_elevations(planes, g.x0, g.y0, g.tile, bev[:, :2]) + CAR_HALF_HEIGHT
        n = len(bev)
        value = np.full(n, p.probability)
        return Detections(frame, Boxes(bev, z, np.full(n, CAR_HALF_HEIGHT)), value, value.copy(), cov, sensor,
                          {"fragment": frag})


def _ring_selections(rings: NDArray[np.int64], wanted: list[int]) -> list[slice | NDArray[np.bool_]]:
    """Row selection of each wanted ring: a slice when the rings come in file order (the usual case,
    ~100× cheaper than a mask over the whole sweep), else a boolean mask (elevation fallback)."""
    if len(rings) and bool((rings[1:] >= rings[:-1]).all()):
        bounds = np.searchsorted(rings, np.asarray(wanted), side="left"), np.searchsorted(rings, wanted, side="right")
        return [slice(int(a), int(b)) for a, b in zip(*bounds, strict=True)]
    return [rings == ring for ring in wanted]


def _empty(frame: int, sensor: str) -> Detections:
    """A batch without rows that still carries the ``fragment`` column and 3-D box fields."""
    return Detections(frame, Boxes.empty(with_height=True), np.zeros(0), np.zeros(0), np.zeros((0, 5, 5)), sensor,
                      {"fragment": np.zeros(0, dtype=bool)})
