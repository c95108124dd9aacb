"""Per-frame measurements of one KITTI tracking sweep for the tracking part of ``mode=lidar_check``.

:mod:`framework.lidar.tracking_check` feeds every frame of sequence 0000 twice through
:meth:`TrackingMeasurer.measure`, once with the real sweep and once with the simulated one, and
compares the two sets of numbers. This module only measures; tolerances and the report live there.

What one sweep yields (:class:`FrameMeasurement`), every number computed the same way for both
sources:

* the sweep statistics of :func:`framework.lidar.validation.sweep_statistics` (points per sweep,
  per ring group, per range bin, ground fraction);
* per labelled vehicle (Car, Van, Truck; label boxes moved into the velodyne frame): its distance,
  the points inside its box (:func:`framework.lidar.validation.points_in_box`) and the ground
  elevation under its centre from the sweep's own per-tile ground fit (BEV frame);
* the occlusion image and the tile visibility exactly as PDFMHT computes them with
  ``tracker.visibility=lidar`` (:func:`framework.lidar.occlusion.lidar_visibility`);
* the rows of the sparse-lidar segmenter (``detector=sparse_lidar``, six lasers), each either near
  a labelled vehicle or *false* (see :data:`FALSE_SEGMENT_DISTANCE`);
* the VoxelJones detections (``detector=voxeljones``) as a KITTI AP frame plus their false positives.

Why the sweeps are cropped first (:attr:`TrackingMeasurer.sensor`): the embedded real sweeps hold the
front half only (|azimuth| ≤ 90°) and the simulator casts ±``SensorParams.azimuth_half_fov_deg``
(71°); every statistic, including the ground fit, the visibility and both detectors, sees only the
window both sources cover, so neither side is charged for points the other cannot have.

How the plugin-specific parts are reached (the layering rule: framework code never imports a
plugin, ``tests/framework/test_layering.py``): what is geometry or evaluation is framework code and
is imported directly (the tile grid :mod:`framework.geometry.grid`, the lidar tile visibility
:func:`framework.lidar.occlusion.lidar_visibility` that PDFMHT calls, KITTI BEV AP
:mod:`framework.evaluation.bev_ap`); the two detectors are built by name through the plugin
registry, as a run builds them; and the two numbers the VoxelJones rows are judged with are this
check's own constants (:data:`VOXELJONES_VIEW`, :data:`REPORT_PROBABILITY`), kept equal to the
detector table's by a test. So the check still measures the built-in plugins, but removing or
replacing one breaks only the check, never the framework's imports.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from framework.evaluation.bev_ap import frame_from_labels
from framework.geometry.grid import GridSpec
from framework.geometry.iou import bev_iou_matrix
from framework.ground_truth import CAR, CATEGORY_CODES, VAN, GroundTruth
from framework.kitti.calib import read_calibration
from framework.kitti.labels import read_tracking_labels
from framework.kitti.layout import KittiTrackingRoot
from framework.kitti.lidar import read_velodyne, velodyne_path
from framework.lidar.ground import ground_height
from framework.lidar.occlusion import lidar_visibility, occlusion_image
from framework.lidar.points import laser_rings, velodyne_to_bev
from framework.lidar.scene import bev_to_velo
from framework.lidar.sensor import SensorParams, in_azimuth_window
from framework.lidar.simulator import SimulatorParams, simulate_tracking_frame
from framework.lidar.validation import points_in_box, sweep_statistics
from framework.types import Boxes, FrameInputs

#: A sweep provider: frame → ``(M, 4)`` float32 velodyne points (real file, simulator, cache, a test's stub).
SweepProvider = Callable[[int], NDArray[np.float32]]

#: The sequence whose real sweeps are embedded.
SEQUENCE = 0
#: Azimuth half-width [deg] of the embedded real sweeps (the front half of each revolution).
REAL_HALF_FOV_DEG = 90.0
#: Label categories that count as vehicles.
VEHICLE_CATEGORIES = ("Car", "Van", "Truck")
#: A sparse-lidar row (box or fragment) whose centre lies farther than this from the footprint of
#: every labelled vehicle is a false segment [m]. Why the footprint and not the box centre: a
#: fragment is a piece of the outline the laser caught, which for a 2.5 m-long truck half or a car
#: seen end-on lies 2–6 m from the label centre; 2 m from the footprint covers the segmenter's own
#: offset (the module doc of :mod:`plugins.detectors.sparse_lidar.detector`: up to ~2.2 m for a ring
#: over the bonnet) without crediting clutter farther away.
FALSE_SEGMENT_DISTANCE = 2.0
#: VoxelJones: a detection matching no labelled Car or Van at this BEV IoU is a false positive.
FP_IOU = 0.5
#: VoxelJones AP region ``(x_min, x_max, |y|_max)`` [m]: the detector's own region (its check tiles
#: span x ∈ [3, 51) m), cars outside are not charged. The same as the detector table's ``VIEW``
#: (``plugins.detectors.voxeljones.table``; a test keeps them equal), so the check's AP rows and the
#: table's AP mean the same thing.
VOXELJONES_VIEW = (3.0, 51.0, 48.0)
#: VoxelJones false positives count above this detection probability: the tracker's reporting
#: threshold, as in the object-frame detector check (``plugins.detectors.voxeljones.check``; a test
#: keeps them equal).
REPORT_PROBABILITY = 0.1


def real_sweeps(root: str | Path, sequence: int = SEQUENCE) -> SweepProvider:
    """Provider of the real sweeps under ``root`` (``training/velodyne/NNNN/NNNNNN.bin[.xz]``)."""
    return lambda frame: read_velodyne(velodyne_path(root, sequence, frame))


def simulated_sweeps(root: str | Path, params: SimulatorParams, cache_dir: str | Path | None = None,
                     sequence: int = SEQUENCE) -> SweepProvider:
    """Provider of simulated sweeps, through :class:`~framework.lidar.cache.LidarCache` when ``cache_dir`` is set."""
    if cache_dir is None:
        return lambda frame: simulate_tracking_frame(root, sequence, frame, params)
    from framework.lidar.cache import LidarCache

    cache = LidarCache(cache_dir, params)
    return lambda frame: cache.sweep(root, sequence, frame)


def frames_with_real_sweeps(root: str | Path, frames: range | list[int], sequence: int = SEQUENCE) -> list[int]:
    """The frames of ``frames`` whose real sweep exists under ``root``."""
    return [int(f) for f in frames if velodyne_path(root, sequence, int(f)).is_file()]


def footprint_distance(xy: NDArray, bev: NDArray) -> NDArray[np.float64]:
    """``(M, N)`` distance [m] of points ``xy (M, 2)`` to the footprints of BEV boxes ``(N, 5)`` (0 inside)."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    bev = np.asarray(bev, dtype=np.float64).reshape(-1, 5)
    rel = xy[:, None, :] - bev[None, :, :2]
    c, s = np.cos(bev[:, 2]), np.sin(bev[:, 2])
    lx = c * rel[..., 0] + s * rel[..., 1]
    ly = -s * rel[..., 0] + c * rel[..., 1]
    return np.hypot(np.maximum(np.abs(lx) - bev[:, 3], 0.0), np.maximum(np.abs(ly) - bev[:, 4], 0.0))


@dataclass
class FrameMeasurement:
    """Everything measured on one sweep (see the module doc).

    Attributes
    ----------
    sweep
        :func:`~framework.lidar.validation.sweep_statistics` plus ``false segments``,
        ``vehicle segments`` (sparse lidar), ``voxeljones false positives`` and ``voxeljones detections``.
    vehicle_points, vehicle_ground
        ``(V,)`` per labelled vehicle of the frame (order of :attr:`FrameLabels.vehicles`): points in
        its box, ground elevation [m, BEV frame] under its centre (NaN outside the tile grid).
    visibility
        ``(nx, ny)`` PDFMHT lidar tile visibility (0 off the check tiles).
    image
        ``(55, 200)`` occlusion image (max BEV range per ring and azimuth bin, 0 = no return).
    ap_frame
        The KITTI AP frame of the VoxelJones detections (:func:`framework.evaluation.bev_ap.frame_from_labels`,
        region :data:`VOXELJONES_VIEW`).
    """

    sweep: dict[str, float]
    vehicle_points: NDArray[np.int64]
    vehicle_ground: NDArray[np.float64]
    visibility: NDArray[np.float64]
    image: NDArray[np.float64]
    ap_frame: tuple = field(default_factory=tuple)


@dataclass(frozen=True)
class FrameLabels:
    """The labelled vehicles of one frame, in both frames of reference.

    ``index`` are rows of the frame's :class:`GroundTruth`; ``bev`` the BEV boxes; ``centre``, ``yaw``,
    ``half`` the velodyne-frame boxes of :func:`~framework.lidar.validation.points_in_box`;
    ``distance`` the velodyne-frame horizontal distance [m]; ``bottom`` the box bottom [m, BEV z].
    """

    gt: GroundTruth
    index: NDArray[np.int64]
    category: NDArray[np.int8]
    track_id: NDArray[np.int64]
    bev: NDArray[np.float64]
    centre: NDArray[np.float64]
    yaw: NDArray[np.float64]
    half: NDArray[np.float64]
    distance: NDArray[np.float64]
    bottom: NDArray[np.float64]


class TrackingMeasurer:
    """Measures sweeps of one labelled tracking sequence (labels, calibration and detectors built once).

    Attributes
    ----------
    sensor
        The simulator's sensor with its azimuth window narrowed to what both sources cover
        (min of the simulated window and :data:`REAL_HALF_FOV_DEG`).
    """

    def __init__(self, root: str | Path, params: SimulatorParams | None = None, sequence: int = SEQUENCE) -> None:
        from framework.plugins import build_registry  # lazily: the registry imports every plugin

        params = params or SimulatorParams()
        tree = KittiTrackingRoot(root)
        self.sequence = int(sequence)
        self.labels = read_tracking_labels(tree.label_path(sequence))
        self.calibration = read_calibration(tree.calib_path(sequence))
        half = min(params.sensor.azimuth_half_fov_deg, REAL_HALF_FOV_DEG)
        self.sensor: SensorParams = replace(params.sensor, azimuth_half_fov_deg=half)
        self.spec = GridSpec()
        registry = build_registry()
        self.sparse = registry.get("detector", "sparse_lidar").build({})
        self.sparse.set_calibration(self.calibration)
        self.voxeljones = registry.get("detector", "voxeljones").build({})
        self.voxeljones.set_calibration(self.calibration)
        self._b2v = bev_to_velo(self.calibration)
        self._vehicle_codes = np.array([CATEGORY_CODES[c] for c in VEHICLE_CATEGORIES])
        self._frame_labels: dict[int, FrameLabels] = {}

    def crop(self, points: NDArray) -> NDArray[np.float32]:
        """The points inside the common azimuth window, in their file order (laser rings stay recoverable)."""
        points = np.asarray(points, dtype=np.float32)
        return points[in_azimuth_window(points, self.sensor)]

    def frame_labels(self, frame: int) -> FrameLabels:
        """The labelled vehicles of ``frame`` whose centre lies in the common window (cached)."""
        if frame in self._frame_labels:
            return self._frame_labels[frame]
        gt = self.labels.get(frame)
        if gt is None:  # past the last labelled frame: no objects
            gt = GroundTruth(frame, np.zeros(0, np.int64), np.zeros(0, np.int8), np.zeros(0), np.zeros(0, np.int64),
                             np.zeros((0, 4)), Boxes.empty(with_height=True))
        index = np.flatnonzero(np.isin(gt.category, self._vehicle_codes))
        bev = gt.boxes.bev[index]
        z = gt.boxes.z[index] if gt.boxes.z is not None else np.full(len(index), -0.8)
        hh = gt.boxes.half_height[index] if gt.boxes.half_height is not None else np.full(len(index), 0.8)
        t = self._b2v
        centre = np.column_stack([bev[:, 0], bev[:, 1], z]) @ t[:3, :3].T + t[:3, 3]
        direction = np.column_stack([np.cos(bev[:, 2]), np.sin(bev[:, 2]), np.zeros(len(index))]) @ t[:3, :3].T
        keep = in_azimuth_window(centre, self.sensor) if len(index) else np.zeros(0, dtype=bool)
        labels = FrameLabels(gt, index[keep], gt.category[index][keep], gt.track_id[index][keep], bev[keep],
                             centre[keep], np.arctan2(direction[keep, 1], direction[keep, 0]),
                             np.column_stack([bev[:, 3], bev[:, 4], hh])[keep],
                             np.hypot(centre[keep, 0], centre[keep, 1]), (z - hh)[keep])
        self._frame_labels[frame] = labels
        return labels

    def measure(self, frame: int, points: NDArray) -> FrameMeasurement:
        """All statistics of one sweep of ``frame`` (cropped to the common window here)."""
        pts = self.crop(points)
        labels = self.frame_labels(frame)
        sweep = sweep_statistics(pts, self.sensor)
        n_points = np.array([points_in_box(pts, labels.centre[k], float(labels.yaw[k]), labels.half[k])
                             for k in range(len(labels.index))], dtype=np.int64)

        # PDFMHT's lidar visibility (tracker.visibility=lidar) and the ground planes it fits on the way
        visibility, planes = lidar_visibility(self.spec, pts, self.calibration)
        bev_pts = velodyne_to_bev(pts, self.calibration)
        image = occlusion_image(bev_pts, laser_rings(pts))
        ground = np.full(len(labels.index), np.nan)
        if len(labels.index):
            inside = self.spec.inside(self.spec.tile_of(labels.bev[:, :2]))
            ground[inside] = ground_height(planes, self.spec, labels.bev[inside, :2])

        inputs = FrameInputs(frame=frame, ego_from_previous=np.eye(4), future_ego=np.zeros((0, 4, 4)), lidar=pts,
                             lidar_is_stand_in=False)
        # sparse lidar: every row of every ring, box or fragment
        rows = [b.boxes.bev[:, :2] for b in self.sparse.detect(inputs) if len(b)]
        seg_xy = np.vstack(rows) if rows else np.zeros((0, 2))
        if len(seg_xy) and len(labels.bev):
            near = footprint_distance(seg_xy, labels.bev).min(axis=1) <= FALSE_SEGMENT_DISTANCE
        else:
            near = np.zeros(len(seg_xy), dtype=bool)

        det = self.voxeljones.detect(inputs)
        ap_frame = frame_from_labels(labels.gt, det.boxes.bev, det.score, VOXELJONES_VIEW)
        gt = labels.gt
        cars = gt.boxes.bev[(gt.category == CAR) | (gt.category == VAN)]
        reported = det.boxes.bev[det.probability > REPORT_PROBABILITY]
        if len(reported) and len(cars):
            explained = bev_iou_matrix(reported, cars).max(axis=1) >= FP_IOU
        else:
            explained = np.zeros(len(reported), dtype=bool)
        sweep.update({"false segments": float((~near).sum()), "vehicle segments": float(near.sum()),
                      "voxeljones false positives": float((~explained).sum()),
                      "voxeljones detections": float(len(reported))})
        return FrameMeasurement(sweep, n_points, ground, visibility, image, ap_frame)


@dataclass
class Measured:
    """Both sweeps' measurements of the checked frames (input of :func:`.tracking_check.summarise`)."""

    frames: list[int]
    real: dict[int, FrameMeasurement]
    simulated: dict[int, FrameMeasurement]
    vehicles: pd.DataFrame  # one row per vehicle sighting: frame, track, distance, points / ground per source


def measure_frames(measurer: TrackingMeasurer, frames: list[int], real: SweepProvider,
                   simulated: SweepProvider) -> Measured:
    """Measure the real and the simulated sweep of every frame."""
    out = Measured(list(frames), {}, {}, pd.DataFrame())
    rows = []
    for frame in frames:
        r = measurer.measure(frame, real(frame))
        s = measurer.measure(frame, simulated(frame))
        out.real[frame], out.simulated[frame] = r, s
        labels = measurer.frame_labels(frame)
        for k in range(len(labels.index)):
            rows.append({"frame": frame, "track": int(labels.track_id[k]), "distance": float(labels.distance[k]),
                         "points_real": int(r.vehicle_points[k]), "points_sim": int(s.vehicle_points[k]),
                         "ground_real": float(r.vehicle_ground[k]), "ground_sim": float(s.vehicle_ground[k]),
                         "label_bottom": float(labels.bottom[k])})
    out.vehicles = pd.DataFrame(rows, columns=["frame", "track", "distance", "points_real", "points_sim",
                                               "ground_real", "ground_sim", "label_bottom"])
    return out
