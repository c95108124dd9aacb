"""Pictures of a real sweep beside its simulated twin: bird's-eye view and range image.

Why both views: the bird's-eye view shows where the returns are (walls, cars, the ground's ring
pattern); the range image (rings × azimuth, coloured by range) shows which beams return at all,
which is what the dropout and occlusion models decide.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from numpy.typing import NDArray

from framework.geometry.bev import bev_corners
from framework.io import atomic_save
from framework.lidar.scene import bev_to_velo
from framework.lidar.sensor import SensorParams, in_azimuth_window, rings_by_elevation
from framework.types import Boxes, Calibration


def range_image(points: NDArray, sensor: SensorParams) -> NDArray[np.float64]:
    """``(L, A)`` range [m] image over the simulated window (NaN where no return)."""
    pts = points[in_azimuth_window(points, sensor)]
    az = sensor.azimuths()
    step = np.radians(sensor.azimuth_step_deg)
    col = np.clip(np.round((az[0] - np.arctan2(pts[:, 1], pts[:, 0])) / step).astype(np.int64), 0, len(az) - 1)
    ring = rings_by_elevation(pts, sensor)
    image = np.full((sensor.n_lasers, len(az)), np.nan)
    image[ring, col] = np.linalg.norm(pts[:, :3], axis=1)
    return image


def _velo_corners(boxes: Boxes, calibration: Calibration) -> NDArray[np.float64]:
    """``(N, 4, 2)`` BEV box corners in velodyne x, y."""
    corners = bev_corners(boxes.bev)
    flat = np.concatenate([corners.reshape(-1, 2), np.zeros((corners.size // 2, 1))], axis=1)
    t = bev_to_velo(calibration)
    return (flat @ t[:3, :3].T + t[:3, 3])[:, :2].reshape(-1, 4, 2)


def render_pair(real: NDArray | None, simulated: NDArray, sensor: SensorParams, stem: str | Path,
                boxes: Boxes | None = None, calibration: Calibration | None = None,
                titles: tuple[str, str] = ("real", "simulated")) -> list[Path]:
    """Write ``<stem>_bev.png`` and ``<stem>_range.png`` (real left, simulated right).

    ``real`` may be ``None`` (a tracking frame without a real sweep): the left panel then says so.
    Labelled ``boxes`` (BEV frame, with ``calibration``) are drawn in the bird's-eye views.
    """
    stem = Path(stem)
    clouds = [real, simulated]
    corners = None
    if boxes is not None and calibration is not None and len(boxes):
        corners = _velo_corners(boxes, calibration)

    fig, axes = plt.subplots(1, 2, figsize=(14, 7), sharex=True, sharey=True)
    for ax, pts, title in zip(axes, clouds, titles, strict=True):
        ax.set_title(title)
        ax.set_aspect("equal")
        ax.set_xlim(-5, 80)
        ax.set_ylim(-40, 40)
        ax.set_xlabel("x forward [m]")
        if pts is None:
            ax.text(0.5, 0.5, "no real sweep", transform=ax.transAxes, ha="center")
            continue
        pts = pts[in_azimuth_window(pts, sensor)]
        ax.scatter(pts[:, 0], pts[:, 1], s=0.2, c=np.clip(pts[:, 2], -2.0, 2.0), cmap="viridis", linewidths=0)
        if corners is not None:
            for c in corners:
                ax.plot(*np.vstack([c, c[:1]]).T, color="red", linewidth=1.0)
    axes[0].set_ylabel("y left [m]")
    fig.tight_layout()
    bev_path = stem.with_name(stem.name + "_bev.png")
    atomic_save(bev_path, lambda p: fig.savefig(p, dpi=110, format="png"))
    plt.close(fig)

    fig, axes = plt.subplots(2, 1, figsize=(14, 5), sharex=True)
    half = sensor.azimuth_half_fov_deg
    for ax, pts, title in zip(axes, clouds, titles, strict=True):
        ax.set_title(title)
        ax.set_ylabel("ring")
        if pts is None:
            ax.text(0.5, 0.5, "no real sweep", transform=ax.transAxes, ha="center")
            continue
        im = ax.imshow(range_image(pts, sensor), aspect="auto", cmap="turbo", vmin=0, vmax=80,
                       extent=(half, -half, sensor.n_lasers - 0.5, -0.5), interpolation="nearest")
    axes[1].set_xlabel("azimuth [deg] (left ← → right)")
    fig.colorbar(im, ax=axes, label="range [m]")
    range_path = stem.with_name(stem.name + "_range.png")
    atomic_save(range_path, lambda p: fig.savefig(p, dpi=110, format="png"))
    plt.close(fig)
    return [bev_path, range_path]


def render_tracking_frame(root: str | Path, sequence: int, frame: int, out_dir: str | Path,
                          params: object | None = None) -> list[Path]:
    """Pictures of a KITTI tracking frame's simulated sweep (beside the real one if ``root`` has it).

    Writes ``<out_dir>/tracking_SSSS_FFFFFF_{bev,range}.png`` with the frame's labelled boxes drawn.
    """
    from framework.ground_truth import DONTCARE
    from framework.kitti.calib import read_calibration
    from framework.kitti.labels import read_tracking_labels
    from framework.kitti.layout import KittiTrackingRoot
    from framework.kitti.lidar import read_velodyne, velodyne_path
    from framework.lidar.simulator import SimulatorParams, simulate_tracking_frame

    params = params if isinstance(params, SimulatorParams) else SimulatorParams()
    tree = KittiTrackingRoot(root)
    simulated = simulate_tracking_frame(root, sequence, frame, params)
    real_path = velodyne_path(root, sequence, frame)
    real = read_velodyne(real_path) if real_path.is_file() else None
    gt = read_tracking_labels(tree.label_path(sequence)).get(frame)
    boxes = gt.boxes.take(np.flatnonzero(gt.category != DONTCARE)) if gt is not None else None
    stem = Path(out_dir) / f"tracking_{sequence:04d}_{frame:06d}"
    return render_pair(real, simulated, params.sensor, stem, boxes=boxes,
                       calibration=read_calibration(tree.calib_path(sequence)),
                       titles=("real KITTI sweep" if real is not None else "real sweep (not in this tree)",
                               f"simulated, sequence {sequence:04d} frame {frame}"))
