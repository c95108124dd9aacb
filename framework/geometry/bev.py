"""Conversions between KITTI camera boxes and BEV boxes, box corners and image projection.

KITTI labels and detections describe a 3-D box in the rectified camera-2 frame (x right, y down,
z forward) by its bottom-centre (x, y, z), its size (h, w, l) and rotation_y about the camera's y
axis. PersistBench works in the BEV frame (x forward, y left, z up; SPEC "Conventions"):

* x_bev = z_cam, y_bev = -x_cam, z_bev (box centre) = -(y_cam - h/2)
* heading = 3π/2 - rotation_y, wrapped to [-π, π)
* half_length = l/2, half_width = w/2, half_height = h/2

The rectified camera-2 frame is treated as the BEV origin, as the authors' code does (it costs
about 6 cm and 0.5°; SPEC "Conventions").
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from framework.types import Boxes, wrap_angle


def camera_to_bev(hwl: NDArray, xyz: NDArray, rotation_y: NDArray) -> Boxes:
    """BEV boxes from KITTI camera boxes.

    Parameters
    ----------
    hwl
        ``(N, 3)`` height, width, length [m].
    xyz
        ``(N, 3)`` bottom-centre in rectified camera coordinates [m].
    rotation_y
        ``(N,)`` rotation about the camera y axis [rad].
    """
    hwl = np.asarray(hwl, dtype=np.float64).reshape(-1, 3)
    xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    ry = np.asarray(rotation_y, dtype=np.float64).reshape(-1)
    bev = np.column_stack([xyz[:, 2], -xyz[:, 0], wrap_angle(1.5 * np.pi - ry), hwl[:, 2] / 2, hwl[:, 1] / 2])
    return Boxes(bev, -(xyz[:, 1] - hwl[:, 0] / 2), hwl[:, 0] / 2)


def bev_to_camera(boxes: Boxes, default_height: float = 1.7, camera_height: float = 1.65) -> dict[str, NDArray]:
    """KITTI camera fields of BEV boxes (inverse of :func:`camera_to_bev`).

    Boxes without heights get ``default_height`` and a bottom on flat ground ``camera_height``
    below the camera (SPEC §2.3 builds evaluation boxes 1.7 m high on the ground).

    Returns
    -------
    dict
        ``hwl (N, 3)``, ``xyz (N, 3)`` bottom centre, ``rotation_y (N,)``, ``alpha (N,)``.
    """
    bev = boxes.bev
    if boxes.has_height:
        h = 2 * boxes.half_height
        y_bottom = -(boxes.z - boxes.half_height)
    else:
        h = np.full(len(bev), default_height)
        y_bottom = np.full(len(bev), camera_height)
    xyz = np.column_stack([-bev[:, 1], y_bottom, bev[:, 0]])
    ry = wrap_angle(1.5 * np.pi - bev[:, 2])
    alpha = wrap_angle(ry - np.arctan2(xyz[:, 0], xyz[:, 2]))
    hwl = np.column_stack([h, 2 * bev[:, 4], 2 * bev[:, 3]])
    return {"hwl": hwl, "xyz": xyz, "rotation_y": ry, "alpha": alpha}


def bev_corners(bev: NDArray) -> NDArray:
    """``(N, 4, 2)`` corners of BEV boxes, counter-clockwise (front-left, rear-left, rear-right, front-right)."""
    bev = np.asarray(bev, dtype=np.float64).reshape(-1, 5)
    c, s = np.cos(bev[:, 2]), np.sin(bev[:, 2])
    sign_l = np.array([1.0, -1.0, -1.0, 1.0])
    sign_w = np.array([1.0, 1.0, -1.0, -1.0])
    dl = bev[:, 3:4] * sign_l
    dw = bev[:, 4:5] * sign_w
    x = bev[:, 0:1] + c[:, None] * dl - s[:, None] * dw
    y = bev[:, 1:2] + s[:, None] * dl + c[:, None] * dw
    return np.stack([x, y], axis=-1)


def project_to_image(boxes: Boxes, P2: NDArray, default_height: float = 1.7,
                     camera_height: float = 1.65) -> tuple[NDArray, NDArray]:
    """Image boxes of BEV boxes, as the evaluation's field-of-view filter needs (SPEC §2.3).

    Returns
    -------
    bbox : ``(N, 4)`` x1, y1, x2, y2 [px] of the projected 3-D box (unclipped); rows with a corner
        behind the camera are NaN.
    depth_ok : ``(N,)`` bool, False where a corner lies behind the camera (z < 0.1 m).
    """
    n = len(boxes)
    if n == 0:
        return np.zeros((0, 4)), np.zeros(0, bool)
    cam = bev_to_camera(boxes, default_height, camera_height)
    corners = bev_corners(boxes.bev)  # (N, 4, 2) BEV x-y
    # camera x = -y_bev, z = x_bev; y spans bottom .. bottom - h
    x_cam = np.repeat(-corners[:, :, 1], 2, axis=1)
    z_cam = np.repeat(corners[:, :, 0], 2, axis=1)
    y_cam = np.tile(np.stack([cam["xyz"][:, 1], cam["xyz"][:, 1] - cam["hwl"][:, 0]], axis=1), (1, 4))
    pts = np.stack([x_cam, y_cam, z_cam, np.ones_like(x_cam)], axis=-1)  # (N, 8, 4)
    proj = pts @ np.asarray(P2).T  # (N, 8, 3)
    depth_ok = np.all(proj[:, :, 2] > 0.1, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = proj[:, :, 0] / proj[:, :, 2]
        v = proj[:, :, 1] / proj[:, :, 2]
    bbox = np.column_stack([u.min(1), v.min(1), u.max(1), v.max(1)])
    bbox[~depth_ok] = np.nan
    return bbox, depth_ok
