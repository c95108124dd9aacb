"""Settle the heading of directions 2 and 3 (SPEC §4.2's possible π flip) on the real frames.

Why a study and not just the raw frames: every labelled car in the six embedded frames heads
≈ 0 or ≈ π in BEV, where directions 0/1 fire and both candidate mappings agree. To exercise
directions 2 and 3, each labelled Car's surroundings (points within 4.5 m of its centre in BEV)
are rotated about its centre by φ ∈ {±π/2, ±3π/8, ±π/4}; the car then heads label + φ, real
points in a real scene, and the detector must use directions 2/3 for |φ| near π/2. For every
detection matched to the rotated label (BEV IoU ≥ 0.3) we compare, modulo 2π, the label heading
with the heading reported under the derived mapping (θ_a, θ_a + π, θ_a − π/2, θ_a + π/2) and
under the authors' code mapping (θ_a + (dir mod 2)·π + (dir div 2)·π/2).

Run: ``python -m plugins.detectors.voxeljones.heading_study``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from framework.api import wrap_angle
from framework.geometry.iou import bev_iou_matrix
from framework.kitti.lidar import read_velodyne
from framework.lidar.objects import object_paths, read_object_calibration
from framework.lidar.points import velodyne_to_bev
from plugins.detectors.voxeljones.cascade import (
    ANGLE_STEP,
    CODE_DIRECTION_HEADING,
    DIRECTION_HEADING,
    OUT_ANGLE,
    OUT_DIR,
)
from plugins.detectors.voxeljones.check import read_object_frame_labels
from plugins.detectors.voxeljones.detector import VoxelJones, VoxelJonesParams

OBJECT_ROOT = Path(__file__).resolve().parents[3] / "data" / "kitti_object"
ROTATIONS = (math.pi / 2, -math.pi / 2, 3 * math.pi / 8, -3 * math.pi / 8, math.pi / 4, -math.pi / 4, 0.0)
RADIUS = 4.5


def rotate_about(points: np.ndarray, centre: np.ndarray, phi: float, radius: float = RADIUS) -> np.ndarray:
    """Copy of BEV ``points`` with those within ``radius`` of ``centre`` (x, y) rotated by ``phi`` about it."""
    out = points.copy()
    d = out[:, :2] - centre
    near = np.hypot(d[:, 0], d[:, 1]) < radius
    c, s = math.cos(phi), math.sin(phi)
    out[near, 0] = centre[0] + c * d[near, 0] - s * d[near, 1]
    out[near, 1] = centre[1] + s * d[near, 0] + c * d[near, 1]
    return out


def study(object_root: Path = OBJECT_ROOT) -> list[dict]:
    """One row per (car, rotation) with a matched detection: direction used and both heading errors."""
    # rectified points, as the study was measured (its rotations are about the label, which sits on
    # the rectified points; the point frame does not change which direction fires)
    det = VoxelJones(VoxelJonesParams(point_frame="rectified"))
    rows = []
    for index in range(6):
        paths = object_paths(object_root, index)
        points = velodyne_to_bev(read_velodyne(paths["velodyne"]), read_object_calibration(object_root, index))
        labels = read_object_frame_labels(paths["label"])
        cars = labels["bev"][(labels["type"] == "Car") & (labels["bev"][:, 0] < 50)]
        for car in cars:
            for phi in ROTATIONS:
                target = car.copy()
                target[2] = float(wrap_angle(car[2] + phi))
                batch = det.detect_bev(rotate_about(points, car[:2], phi), index)
                if not len(batch):
                    continue
                iou = bev_iou_matrix(batch.boxes.bev, target[None])[:, 0]
                best = int(np.argmax(iou))
                if iou[best] < 0.3:
                    continue
                window = batch.extras["window"][best]
                theta = window[OUT_ANGLE] * ANGLE_STEP
                d = int(window[OUT_DIR])
                rows.append({
                    "frame": index, "car_x": float(car[0]), "phi": phi, "direction": d, "iou": float(iou[best]),
                    "err_derived": float(wrap_angle(theta + DIRECTION_HEADING[d] - target[2])),
                    "err_code": float(wrap_angle(theta + CODE_DIRECTION_HEADING[d] - target[2])),
                })
    return rows


def main() -> None:
    """Print the study and its summary per direction."""
    rows = study()
    for r in rows:
        print(f"frame {r['frame']} car x={r['car_x']:5.1f} phi={r['phi']:+.3f} dir {r['direction']} "
              f"IoU {r['iou']:.2f}  err derived {r['err_derived']:+.2f}  err code {r['err_code']:+.2f}")
    for d in range(4):
        sel = [r for r in rows if r["direction"] == d]
        ok_d = sum(abs(r["err_derived"]) < 0.5 for r in sel)
        ok_c = sum(abs(r["err_code"]) < 0.5 for r in sel)
        print(f"direction {d}: {len(sel)} matches; within 0.5 rad mod 2π: derived {ok_d}, code {ok_c}")


if __name__ == "__main__":
    main()
