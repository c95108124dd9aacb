"""The Velodyne HDL-64E S2 as mounted on the KITTI recording car (the simulator's sensor model).

Why a measured table: the HDL-64E's 64 lasers are individually calibrated and their true elevations
deviate from the nominal datasheet layout (upper block of 32 from about +2° in ~1/3° steps, lower
block of 32 from about −8.4° to −24.9° in ~1/2° steps) by up to a few tenths of a degree. The
simulator is validated against real KITTI sweeps (:mod:`framework.lidar.validation`), so the table
below is the per-laser median elevation (seen from the sensor origin, within ±71° of straight
ahead) measured on the six embedded KITTI object sweeps, rings recovered from the point ordering.
It spans +2.60° .. −23.61°: the KITTI sweeps' lowest ring meets the road about 4.0 m from the
sensor, not at the 3.7 m the nominal −24.9° would give.

Why 0.167° azimuth steps, not the datasheet's 0.09°: 0.09° is the S2's resolution at 5 Hz; at the
10 Hz KITTI spin rate the real sweeps hold at most ~2150 points per laser per revolution
(≈ 849 within ±71°), i.e. one return every 0.167° (points-per-ring statistic of the validation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

#: Per-laser elevation [deg], laser 0 highest (median of the six real KITTI object sweeps, see above).
KITTI_ELEVATIONS_DEG: tuple[float, ...] = (
    2.60, 2.22, 1.96, 1.51, 1.23, 0.82, 0.55, 0.19, -0.15, -0.56, -0.85, -1.21, -1.58, -1.91, -2.22, -2.58,
    -2.87, -3.25, -3.54, -3.90, -4.20, -4.54, -4.88, -5.20, -5.55, -5.88, -6.18, -6.45, -6.82, -7.16, -7.39, -7.75,
    -8.37, -8.89, -9.35, -9.73, -10.19, -10.79, -11.29, -11.71, -12.16, -12.58, -13.11, -13.63, -14.20, -14.63,
    -15.12, -15.48, -16.09, -16.61, -17.17, -17.63, -18.13, -18.54, -18.99, -19.54, -20.05, -20.64, -21.12, -21.52,
    -21.97, -22.60, -23.13, -23.61,
)

#: The KITTI car's own body as absorbing boxes in the velodyne frame (x_min, x_max, y_min, y_max,
#: z_min, z_max) [m], a stepped bonnet → windscreen → roof. Tuned against the points per ring of the
#: lowest lasers: in the real sweeps the return rate drops from ~89 % (laser 56, −20.05°) to ~52 %
#: (lasers 62–63) because the bonnet hides the ground ahead, over an azimuth span that widens with
#: depression (about ±10° for laser 57, about ±33° for laser 63).
KITTI_EGO_BOXES: tuple[tuple[float, float, float, float, float, float], ...] = (
    (0.3, 2.5, -0.85, 0.85, -1.73, -0.95),   # bonnet front
    (0.3, 1.9, -0.85, 0.85, -1.73, -0.78),   # bonnet rear / windscreen base
    (-2.4, 1.35, -0.85, 0.85, -1.73, -0.64),  # windscreen top, roof and sensor rack
)


@dataclass(frozen=True, slots=True)
class SensorParams:
    """Geometry and timing of the simulated scanner.

    Attributes
    ----------
    elevations_deg
        Per-laser elevation [deg], laser (ring) 0 highest; :data:`KITTI_ELEVATIONS_DEG`.
    azimuth_step_deg
        Azimuth between successive firings of one laser [deg] (0.167°: points per ring, see module doc).
    azimuth_half_fov_deg
        Simulated azimuth window ±this [deg] around straight ahead: the camera-2 field of view
        (fx ≈ 721 px, 1242 px wide → ±40.6°) plus a 30° margin on each side.
    mount_height
        Height of the sensor origin above the road [m] (KITTI setup: 1.73 m).
    max_range, min_range
        Returns farther than ``max_range`` or nearer than ``min_range`` are not reported [m]. 80 m
        (issue 14; was 120 m): no real KITTI sweep we hold has a point beyond 80.0 m, whether the
        sensor's or the recording's cut (checked on the tuning frames only: every 10th of frames 0-76
        of tracking sequence 0000 and the 8 object frames, maxima 76.3-79.99 m), while with 120 m
        3-13 % of the simulated upper-ring pixels of the object frames lay at 80-120 m.
    rate_hz
        Spin rate (one sweep per frame at KITTI's 10 Hz).
    ego_boxes
        Absorbing boxes of the recording car itself, :data:`KITTI_EGO_BOXES`.
    """

    elevations_deg: tuple[float, ...] = KITTI_ELEVATIONS_DEG
    azimuth_step_deg: float = 0.167
    azimuth_half_fov_deg: float = 71.0
    mount_height: float = 1.73
    max_range: float = 80.0
    min_range: float = 1.0
    rate_hz: float = 10.0
    ego_boxes: tuple[tuple[float, float, float, float, float, float], ...] = KITTI_EGO_BOXES

    @property
    def n_lasers(self) -> int:
        """Number of lasers (64)."""
        return len(self.elevations_deg)

    def elevations(self) -> NDArray[np.float64]:
        """``(L,)`` laser elevations [rad], laser 0 highest."""
        return np.radians(np.asarray(self.elevations_deg, dtype=np.float64))

    def azimuths(self) -> NDArray[np.float64]:
        """``(A,)`` firing azimuths [rad], descending from +half FOV (left) to −half FOV (right).

        Descending because the HDL-64E spins clockwise seen from above; the order only matters for
        the order of points in a sweep (ring by ring, as in KITTI files).
        """
        n = int(np.floor(2 * self.azimuth_half_fov_deg / self.azimuth_step_deg)) + 1
        half = 0.5 * (n - 1) * self.azimuth_step_deg
        return np.radians(half - self.azimuth_step_deg * np.arange(n, dtype=np.float64))


def point_elevations(points: NDArray) -> NDArray[np.float64]:
    """``(M,)`` elevation [rad] of velodyne points seen from the sensor origin."""
    xyz = np.asarray(points, dtype=np.float64)[:, :3]
    return np.arctan2(xyz[:, 2], np.hypot(xyz[:, 0], xyz[:, 1]))


def rings_by_elevation(points: NDArray, sensor: SensorParams) -> NDArray[np.int64]:
    """``(M,)`` ring of every point: the laser whose table elevation is nearest its own elevation.

    Works for any cloud (real or simulated, cropped or reordered); its error is the per-laser
    spread of real elevations around the table (up to ~0.4° in the upper block, see the module
    doc), which is why the validation compares rings in groups of four.
    """
    table = sensor.elevations()
    order = np.argsort(table)
    sorted_table = table[order]
    el = point_elevations(points)
    idx = np.clip(np.searchsorted(sorted_table, el), 1, len(table) - 1)
    left, right = sorted_table[idx - 1], sorted_table[idx]
    nearest = np.where(el - left < right - el, idx - 1, idx)
    return order[nearest].astype(np.int64)


def in_azimuth_window(points: NDArray, sensor: SensorParams) -> NDArray[np.bool_]:
    """``(M,)`` True for points inside the simulated azimuth window (±half FOV)."""
    xyz = np.asarray(points)
    az = np.degrees(np.arctan2(xyz[:, 1].astype(np.float64), xyz[:, 0].astype(np.float64)))
    return np.abs(az) <= sensor.azimuth_half_fov_deg
