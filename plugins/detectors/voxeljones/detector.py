"""The ``voxeljones`` detector: one lidar sweep in, calibrated car detections out (SPEC §4, §1.4).

Pipeline per frame: velodyne → BEV in the model's point frame (:func:`model_points`), per-tile
ground planes (:func:`framework.lidar.ground.fit_ground`), ground-relative voxel layers
(:mod:`.voxels`), the cascade over the VoxelJones check tiles (:mod:`.cascade`), the global top
32 windows, global NMS (:mod:`.nms`), the authors' score → probability mapping, and the boxes in
the labels' frame (:func:`to_label_frame`).

Choices and why:

* **Check tiles** are VoxelJones's own (0.87·x_far > |y|_near + 1, x_far > 3, index x 2..17,
  y 2..29: 268 tiles), not the tracker's 266; the detector covers what it was run on.
* **Point frame**: BT630 gets *unrectified* points (``Tr_velo_to_cam`` without ``R0_rect``), as
  the authors trained it; its boxes then come out in the labels' rectified frame. Models trained by
  :mod:`.training` get rectified points. ``detector.point_frame`` overrides the model's own
  (:attr:`.model.Cascade.point_frame`); the evidence is in :func:`to_label_frame`. Check tiles and
  tile masks apply in the points' frame: the two frames part by at most 0.4 m at 50 m, a seventh
  of a tile.
* **Boxes** are fixed (half length 2.0, half width 0.88; 1.7 m tall standing on the tile's
  ground), as in the authors' output; the trees never estimate size.
* **Probability** (BT630 "post 8/14/19" mapping of SPEC §1.4): s < −3 → 0.0025·s + 0.07, else
  sigmoid(0.82·s − 1), clipped to [0.01, 0.99]; keep p > ``min_probability`` (0.03).
* **Noise**: diagonal with standard deviations (0.6, 0.6, 0.3, 0.6, 0.3) for x, y, heading,
  half length, half width (the authors' VoxelJones sensor values).
* **Tile mask** (track-before-detect, SPEC §6): :meth:`VoxelJones.detect` takes an optional
  ``(20, 32)`` boolean mask; only check tiles inside it are voxelised and scored, so the saving is
  real, and :attr:`VoxelJones.tiles_processed` says how many were.

**Heading (the π flip of SPEC §4.2), settled on the real frames.** The remap of direction 2
(x' = 8 + v, y' = 40 − u) turns the car's +u axis onto grid −y, i.e. heading θ_a − π/2, and
direction 3 onto grid +y, θ_a + π/2; the authors' code reports θ_a + π/2 and θ_a + 3π/2, the
opposite. We use the derived mapping (``cascade.DIRECTION_HEADING``). Evidence from the six
embedded KITTI object frames (``python -m plugins.detectors.voxeljones.heading_study``):

* unmodified frames: every labelled car heads ≈ 0 or ≈ π, so only directions 0/1 fire and both
  mappings agree; the 3 matched "hard" cars agree with their labels modulo 2π (errors −0.01,
  0.05, −0.00 rad);
* each labelled car (x < 50 m; 3 cars) with its surroundings (points within 4.5 m of its centre)
  rotated about its centre by ±π/2, ±3π/8, ±π/4 and 0, so directions 2/3 must fire: of the 11
  matched windows of directions 2/3, the derived mapping is within 0.5 rad of the rotated label
  modulo 2π in **10**, the code's mapping in **1** (it is off by π in the other 10). The
  remaining disagreements (1 of 11 windows in directions 2/3, 2 of 10 in directions 0/1) are
  front/back confusions of the trees themselves, which hit both mappings alike.

The real tracking sweeps of scene 0 settle it without rotating anything: a car turning across the
road fires directions 2/3, and of the 41 such matched windows 38 agree with the derived mapping,
2 with the code's (:func:`to_label_frame`).

The flip only changed the motion sign for the tracker (boxes are symmetric), which is why it went
unnoticed.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numba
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
from framework.lidar.ground import fit_ground, ground_height
from framework.lidar.points import velodyne_to_bev
from plugins.detectors.voxeljones.cascade import DIRECTION_HEADING, OUT_SCORE, run_tiles, windows_to_bev
from plugins.detectors.voxeljones.model import POINT_FRAMES, Cascade, load_model, resolve_model_path
from plugins.detectors.voxeljones.nms import EMPTY, GLOBAL_BUFFER, global_nms
from plugins.detectors.voxeljones.voxels import group_points, needed_tiles, point_layers

#: Fixed output box (SPEC §4.3).
HALF_LENGTH, HALF_WIDTH, HEIGHT = 2.0, 0.88, 1.7
#: Windows kept before global NMS, and the score at or below which a window is "rejected".
TOP_WINDOWS = 32
REJECTED = -20.0
SENSOR = "voxeljones"


@dataclass
class VoxelJonesParams:
    """Config keys ``detector.*`` of ``voxeljones``."""

    #: model name (bt630 → data/voxeljones/BT630.npz) or path to an npz
    model: str = param("bt630", path=True, allow_empty=False)
    #: fraction of check tiles to process (0 = all); the tracker supplies the mask
    subselect: float = param(0.0, ge=0, le=1)
    min_probability: float = param(0.03, ge=0, lt=1)  #: keep p > this (SPEC §1.4)
    #: x, y, θ, l/2, w/2
    noise_std: list[float] = param([0.6, 0.6, 0.3, 0.6, 0.3], gt=0, length=5)
    #: frame of the cascade's input points: auto (the model's, BT630 unrectified), rectified, unrectified
    point_frame: str = param("auto", choices=("auto", *POINT_FRAMES))


def voxeljones_check_tiles(spec: GridSpec, border: int = 2) -> NDArray[np.bool_]:
    """``(nx, ny)`` VoxelJones's check tiles: 0.87·x_far > |y|_near + 1 and x_far > 3, 2-tile border.

    SPEC §4.1 writes the rule with the tile's *far* |y| edge but gives 268 tiles; the far edge
    yields 238 on the default grid, the near edge (the tile's |y| closest to the x axis) exactly
    268, so the count decides: a tile is checked when any part of it lies inside the ~41° cone.
    """
    i = np.arange(spec.nx)
    j = np.arange(spec.ny)
    far_x = spec.x0 + spec.tile * (i + 1.0)
    y_lo = spec.y0 + spec.tile * j
    y_hi = y_lo + spec.tile
    near_y = np.where((y_lo < 0) & (y_hi > 0), 0.0, np.minimum(np.abs(y_lo), np.abs(y_hi)))
    keep = (0.87 * far_x[:, None] > near_y[None, :] + 1.0) & (far_x[:, None] > 3.0)
    inner = np.zeros(spec.shape, dtype=bool)
    inner[border:spec.nx - border, border:spec.ny - border] = True
    return keep & inner


def model_points(lidar: NDArray, calibration: Calibration, point_frame: str) -> NDArray:
    """``(M, 3)`` BEV points of a sweep in ``point_frame`` (``"rectified"`` or ``"unrectified"``).

    ``"rectified"`` is :func:`framework.lidar.points.velodyne_to_bev` (R0_rect · Tr_velo_to_cam, the
    labels' frame); ``"unrectified"`` is the same chain without R0_rect, the frame the authors built
    BT630's training points in (their ``calibs.py``). The axes change to BEV in both.
    """
    if point_frame == "unrectified":
        calibration = replace(calibration, R0_rect=np.eye(3))
    return velodyne_to_bev(lidar, calibration)


def to_label_frame(bev: NDArray, z: NDArray, half_height: NDArray, calibration: Calibration | None,
                   point_frame: str) -> Boxes:
    """The cascade's boxes in the labels' frame (rectified camera → BEV), for points given in ``point_frame``.

    x, y and heading are kept as the cascade gives them; for unrectified points the box centre's
    height is turned by R0_rect (z = row 3 of R0_rect in BEV axes applied to (x, y, z)): R0_rect
    tilts the plane by up to 0.01, 0.1 m of height at 10–20 m. With that, the bottoms of the boxes
    matched to Cars on every 2nd tracking sweep of scene 0 sit +0.030 m above the labels' bottoms,
    against +0.029 m with rectified points.

    **Why BT630 gets unrectified points and no turn of its boxes** (issue 14, item 5; numbers by
    ``python -m plugins.detectors.voxeljones.convention_study``). The labels are in the rectified
    frame; R0_rect turns the BEV plane by 7.45 mrad (2011_09_26; 8.51 mrad on another date of the
    object frames), so a box in the wrong frame lands δ·r to the side of its car. The lateral
    residual (detection − label, perpendicular to the line of sight, + counter-clockwise) of
    BT630's matches, fitted as a + b·r and as b₀·r (standard errors: bootstrap over cars):

    ======================== ===================== =========== ============= ==========================
    points fed to BT630      set (matches / cars)  mean lat.   b₀ [mrad]     mean lat. at 3–15/15–25/25–35 m
    ======================== ===================== =========== ============= ==========================
    rectified (before)       154 sweeps (234 / 9)  +0.129 m    +6.62 ± 1.22  +0.092 / +0.134 / +0.182
    unrectified (now)        154 sweeps (234 / 9)  +0.009 m    −0.02 ± 1.20  +0.043 / −0.010 / −0.003
    unrectified, boxes · R0  154 sweeps (234 / 9)  +0.139 m    +7.06 ± 1.19  +0.114 / +0.131 / +0.202
    rectified (before)       8 object (7 / 7)      +0.170 m    +7.29 ± 0.52
    unrectified (now)        8 object (7 / 7)      −0.045 m    −2.41 ± 1.90
    unrectified, boxes · R0  8 object (7 / 7)      +0.119 m    +4.83 ± 1.88
    ======================== ===================== =========== ============= ==========================

    (a, b) on the sweeps: rectified +0.052 ± 0.043 m, +4.15 ± 1.93 mrad; unrectified +0.073 ±
    0.046 m, −3.45 ± 2.08 mrad. Longitudinal means are −0.006 m in both. Fed rectified points,
    BT630 lands turned by ≈ R0_rect (b₀ 6.6 of 7.45 mrad), on both sides of the road and for cars
    heading either way; fed the authors' unrectified points its boxes need no turn — turning them by
    R0_rect (third row) brings the bias back. Two controls say where the labels are: with no
    detector, shifting each label box to fit its own car's points needs b₀ = +0.36 ± 2.05 mrad
    with rectified points and −6.45 ± 1.89 with unrectified ones (44 boxes, 7 cars); and our own
    model (``persistbench_vj``, trained on rectified points against the same labels) has b₀ =
    +0.71 ± 1.12 mrad with rectified and −6.53 ± 1.54 with unrectified points. So the labels and
    our point transform agree; BT630 itself carries the turn: the authors made its training points
    with ``Tr_velo_to_cam`` alone and matched them to the rectified labels, so the trees learned to
    put a box δ·r beside the points (presumably from the visible faces, which tell the line of
    sight, and the point density, which tells the range). How well they learned the range part is
    not settled: on the real sweeps (a, b) of the rectified run is neither a pure turn (0, 7.45) nor
    a constant shift, and on the simulated sweeps (158 frames of scenes 0–9, 430 matches of 277
    cars) the rectified run is off by a flat +0.11 m (a +0.12 m, b −0.4 mrad), the unrectified one
    by −0.07 m (a +0.09 m, b −6.3 mrad). The frame decision rests on the real sweeps; on the
    simulated ones it moves BEV AP at IoU 0.7 from 24.3 / 37.5 / 38.1 to 29.7 / 38.1 / 38.6 and
    recall at 0.5 / 0.7 from 0.905 / 0.589 to 0.889 / 0.570.

    Heading: no turn, sign change or π/2 offset is needed. With unrectified points 97.4 % of the
    matches are within 0.5 rad of the label modulo 2π (1.3 % off by π: front/back confusions),
    the error modulo π has mean −0.012, median −0.020 and standard deviation 0.115 rad (headings
    come in π/16 = 0.196 rad steps, so R0_rect's 7 mrad cannot show), and of 41 matched windows
    of directions 2/3 (a car turning across the road, headings −2.4 … −0.8 rad) 38 agree with our
    direction mapping and 2 with the authors' code mapping (:mod:`.cascade`).

    Recall of KITTI-hard Cars (IoU 0.5 / 0.7) and BEV AP R40 at IoU 0.7 (easy / moderate / hard),
    rectified → unrectified: 154 sweeps (215 cars) 0.963 / 0.721 → 0.953 / 0.823, AP 32.1 / 42.5 /
    41.3 → 54.3 / 70.7 / 59.8 (AP at 0.5: 55.2 / 73.7 / 73.4 → 61.6 / 76.4 / 75.7); 8 object
    frames (9 cars) 0.778 / 0.556 both, AP 100 / 58.9 / 51.4 → 100 / 62.5 / 55.0 (at 0.5: 100 /
    87.5 / 77.5 → 100 / 82.3 / 72.3).
    """
    if point_frame == "rectified" or calibration is None or len(bev) == 0:
        return Boxes(bev, z, half_height)
    rot = RECT_TO_BEV[:3, :3] @ np.asarray(calibration.R0_rect, np.float64) @ RECT_TO_BEV[:3, :3].T
    z = rot[2, 0] * bev[:, 0] + rot[2, 1] * bev[:, 1] + rot[2, 2] * z
    return Boxes(bev, z, half_height)


def score_to_probability(score: NDArray) -> NDArray:
    """BT630's calibration (SPEC §1.4, "post 8/14/19"), fitted by the authors on matched/unmatched scores."""
    s = np.asarray(score, dtype=np.float64)
    p = np.where(s < -3.0, 0.0025 * s + 0.07, 1.0 / (1.0 + np.exp(-(0.82 * s - 1.0))))
    return np.clip(p, 0.01, 0.99)


class VoxelJones(Detector):
    """VoxelJones lidar car detector running a BT630-format cascade."""

    is_stand_in = False

    def __init__(self, params: VoxelJonesParams, grid: GridSpec | None = None) -> None:
        self.params = params
        if len(params.noise_std) != 5 or min(params.noise_std) <= 0:
            raise ConfigError(f"detector.noise_std must be 5 positive numbers, got {params.noise_std}")
        if not 0.0 <= params.subselect <= 1.0:
            raise ConfigError(f"detector.subselect must lie in [0, 1] (0 = off), got {params.subselect}")
        if params.point_frame not in ("auto", *POINT_FRAMES):
            raise ConfigError(f"detector.point_frame must be auto, {' or '.join(POINT_FRAMES)}, got "
                              f"{params.point_frame!r}")
        self.model: Cascade = load_model(resolve_model_path(params.model))
        #: Frame of the points the cascade gets (:func:`model_points`).
        self.point_frame = self.model.point_frame if params.point_frame == "auto" else params.point_frame
        self.grid = grid or GridSpec()
        self.check_tiles = voxeljones_check_tiles(self.grid)
        self._covariance = np.diag(np.square(np.asarray(params.noise_std, np.float64)))
        self._calibration: Calibration | None = None
        #: (frame, points, planes, empty tiles, point layers) made by :meth:`select_tiles` for the next ``detect``.
        self._prepared: tuple[int, NDArray, NDArray, NDArray, tuple[NDArray, NDArray, NDArray]] | None = None
        self.provenance = f"VoxelJones lidar detector, model {self.model.path.name}, {self.point_frame} points"
        #: Tiles scored in the last call (check tiles ∩ mask).
        self.tiles_processed = 0
        #: Seconds spent in the last call: ground fit, cascade, total.
        self.timings: dict[str, float] = {}

    @property
    def cacheable(self) -> bool:  # type: ignore[override]
        """Full mode is a function of the sweep and the calibration alone; subselection follows the tracker."""
        return self.params.subselect <= 0

    def probability_cutoffs(self) -> dict[str, tuple[float, str | None]]:
        """``min_probability`` is applied last, after NMS, row by row (:meth:`_detect_points`)."""
        return {"min_probability": (self.params.min_probability, None)}

    def start_sequence(self, info: SequenceInfo) -> None:
        """Keep the sequence's calibration (velodyne → BEV)."""
        self._calibration = info.calibration

    def set_calibration(self, calibration: Calibration) -> None:
        """Use ``calibration`` without a :class:`SequenceInfo` (object frames have one per frame)."""
        self._calibration = calibration

    def detect(self, inputs: FrameInputs, tile_mask: NDArray[np.bool_] | None = None) -> Detections:
        """Detections of one sweep; with ``tile_mask (nx, ny)``, only the masked check tiles are processed.

        Raises
        ------
        ConfigError
            No lidar in ``inputs``, or no calibration (call ``start_sequence`` first).
        """
        if inputs.lidar is None:
            raise ConfigError("detector voxeljones needs lidar: set dataset.lidar=real or simulated")
        if self._calibration is None:
            raise ConfigError("detector voxeljones: no calibration (start_sequence was not called)")
        t0 = time.perf_counter()
        if tile_mask is None:
            tile_mask = inputs.tile_mask
        prepared = self._prepared
        layers = None
        if prepared is not None and prepared[0] == inputs.frame:
            _, points, planes, empty, layers = prepared
            if tile_mask is not None:
                # Empty tiles are in the mask for their negative information, but the cascade cannot
                # fire without points, so they cost nothing: skipping them is the point of SPEC §6.
                tile_mask = tile_mask & ~empty
        else:
            points = model_points(inputs.lidar, self._calibration, self.point_frame)
            planes = None
        self._prepared = None
        detections = self._detect_points(points, inputs.frame, tile_mask, planes, layers)
        self.timings["total"] = time.perf_counter() - t0
        return detections

    def select_tiles(self, inputs: FrameInputs, priorities: NDArray[np.float64]) -> NDArray[np.bool_] | None:
        """Track-before-detect (SPEC §6): the check tiles worth detecting, plus every empty one.

        With ``subselect`` = f > 0, the top ``round(f · #check tiles)`` tiles by the tracker's
        priority (already multiplied by visibility) are chosen, plus every *empty* check tile:
        detecting there is nearly free and gives negative information. A tile is empty when fewer
        than 2 points lie 0.25 m above the ground in it, its two lateral neighbours and the three
        tiles nearer the sensor (outside the grid counts 10). ``subselect = 0`` returns ``None``
        (every tile). The ground fit and BEV points are kept for the ``detect`` call that follows.
        """
        if self.params.subselect <= 0 or inputs.lidar is None or self._calibration is None:
            return None
        points = np.ascontiguousarray(model_points(inputs.lidar, self._calibration, self.point_frame)[:, :3],
                                      dtype=np.float64)
        planes = fit_ground(points, self.grid)
        g = self.grid
        *layers, tall = point_layers(points, planes, g.x0, g.y0, g.tile, 0.25)
        empty = self.empty_tiles(tall)
        self._prepared = (inputs.frame, points, planes, empty, tuple(layers))
        check = self.check_tiles
        score = np.where(check & ~empty, np.asarray(priorities, np.float64), 0.0)
        n = min(round(self.params.subselect * int(check.sum())), int((score > 0).sum()))
        mask = check & empty
        mask.flat[np.argsort(-score, axis=None, kind="stable")[:n]] = True
        return mask

    def empty_tiles(self, counts: NDArray) -> NDArray[np.bool_]:
        """Tiles with fewer than 2 tall points (``counts``, :func:`.voxels.point_layers`) in their window."""
        g = self.grid
        padded = np.pad(counts, 1, constant_values=10.0)
        window = sum(padded[1 + dx: 1 + dx + g.nx, 1 + dy: 1 + dy + g.ny] for dx in (-1, 0) for dy in (-1, 0, 1))
        return window < 2

    def detect_bev(self, points: NDArray, frame: int = 0, tile_mask: NDArray[np.bool_] | None = None,
                   planes: NDArray | None = None) -> Detections:
        """Detections from BEV points ``(M, ≥3)`` in the model's frame (:func:`model_points`; ground near z = −1.65).

        ``planes`` defaults to a fresh fit. Boxes are in the labels' frame (:func:`to_label_frame`,
        with the calibration last given; without one, heights stay in the points' frame).
        """
        return self._detect_points(np.ascontiguousarray(np.asarray(points, dtype=np.float64)[:, :3]), frame,
                                   tile_mask, planes, None)

    def _detect_points(self, points: NDArray, frame: int, tile_mask: NDArray[np.bool_] | None,
                       planes: NDArray | None, layers: tuple[NDArray, NDArray, NDArray] | None) -> Detections:
        """:meth:`detect_bev` on contiguous ``(M, 3)`` float64 points, with their :func:`.voxels.point_layers` if made.

        Only the points of tiles within reach of a processed tile are grouped
        (:func:`.voxels.group_points`), so the subselected mode prepares a fraction of the sweep.
        """
        t0 = time.perf_counter()
        g = self.grid
        if planes is None:
            planes = fit_ground(points, g)
        t1 = time.perf_counter()
        if layers is None:
            *layers, _ = point_layers(points, np.ascontiguousarray(planes), g.x0, g.y0, g.tile, math.inf)
        tiles = self.check_tiles
        if tile_mask is not None:
            tile_mask = np.asarray(tile_mask, dtype=bool)
            if tile_mask.shape != self.grid.shape:
                raise ValueError(f"tile mask must have shape {self.grid.shape}, got {tile_mask.shape}")
            tiles = tiles & tile_mask
        index = np.argwhere(tiles).astype(np.int64)
        self.tiles_processed = len(index)
        centres = np.column_stack([g.x0 + g.tile * (index[:, 0] + 0.5), g.y0 + g.tile * (index[:, 1] + 0.5)])
        xs, ys, ks, start = group_points(points, *layers, needed_tiles(tiles))
        m = self.model
        out = run_tiles(xs, ys, ks, start, g.nx, g.ny, index, centres, m.grid_boxes, m.leaves, m.thresholds,
                        m.n_coarse, DIRECTION_HEADING, numba.get_num_threads())
        t2 = time.perf_counter()
        windows = out.reshape(-1, out.shape[-1])
        tile_of = np.repeat(index, out.shape[1], axis=0)
        live = windows[:, OUT_SCORE] > EMPTY
        windows, tile_of = windows[live], tile_of[live]
        top = np.argsort(-windows[:, OUT_SCORE], kind="stable")[:TOP_WINDOWS]
        windows, tile_of = windows[top], tile_of[top]
        tile_centres = np.column_stack([g.x0 + g.tile * (tile_of[:, 0] + 0.5), g.y0 + g.tile * (tile_of[:, 1] + 0.5)])
        xyh = windows_to_bev(windows, tile_centres)
        bev = np.column_stack([xyh, np.full(len(xyh), HALF_LENGTH), np.full(len(xyh), HALF_WIDTH)])
        keep = global_nms(np.ascontiguousarray(bev), np.ascontiguousarray(windows[:, OUT_SCORE]), GLOBAL_BUFFER)
        keep = keep[windows[keep, OUT_SCORE] > REJECTED]
        score = windows[keep, OUT_SCORE]
        prob = score_to_probability(score)
        keep, score, prob = keep[prob > self.params.min_probability], score[prob > self.params.min_probability], \
            prob[prob > self.params.min_probability]
        bev = bev[keep]
        ground = ground_height(planes, g, bev[:, :2]) if len(bev) else np.zeros(0)
        n = len(keep)
        self.timings.update(ground=t1 - t0, cascade=t2 - t1, detect=time.perf_counter() - t0)
        # every array below is a fresh float64/int64 one of this call: no copy, no check (the runner checks)
        boxes = to_label_frame(bev, ground + HEIGHT / 2, np.full(n, HEIGHT / 2), self._calibration, self.point_frame)
        return Detections.trusted(frame, boxes, score, prob, np.repeat(self._covariance[None], n, axis=0), SENSOR,
                                  {"tile": tile_of[keep], "window": windows[keep]})
