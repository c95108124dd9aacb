"""Ego poses of a KITTI tracking sequence: the IMU pose of every frame in the frame-0 IMU frame.

Two sources give the same quantity (:attr:`SequenceInfo.ego_poses`):

* ``training/oxts/NNNN.txt`` — the raw OXTS/GPS-IMU lines of a full KITTI download, converted with
  the devkit's ``convertOxtsToPose`` formula (Mercator projection scaled by the first frame's
  latitude, R = Rz(yaw)·Ry(pitch)·Rx(roll), normalised so that frame 0 is the identity);
* ``training/poses/NNNN.txt`` — 12 numbers per line, the top 3×4 of those poses, as embedded in
  this repository (extracted from Vicomtech's VCD conversion of the same OXTS files).

Raw OXTS is preferred when present because it is the primary data; the embedded poses are a
derived copy.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from framework.errors import InputError
from framework.kitti.parsing import read_text, split_lines

#: Earth radius used by the KITTI devkit's Mercator projection [m].
EARTH_RADIUS = 6378137.0

#: The 30 columns of a raw OXTS line (KITTI raw-data devkit ``dataformat.txt``).
OXTS_COLUMNS = ("lat", "lon", "alt", "roll", "pitch", "yaw", "vn", "ve", "vf", "vl", "vu", "ax", "ay", "az",
                "af", "al", "au", "wx", "wy", "wz", "wf", "wl", "wu", "pos_accuracy", "vel_accuracy", "navstat",
                "numsats", "posmode", "velmode", "orimode")

POSE_COLUMNS = tuple(f"T[{r},{c}]" for r in range(3) for c in range(4))

#: Tolerance on RᵀR = I and det R = 1 for a pose line to count as a rigid transform.
RIGID_TOLERANCE = 1e-6


def _homogeneous(top: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(F, 3, 4)`` → ``(F, 4, 4)`` with bottom row (0, 0, 0, 1)."""
    out = np.zeros((len(top), 4, 4))
    out[:, :3, :] = top
    out[:, 3, 3] = 1.0
    return out


def _rigid_inverse(pose: NDArray[np.float64]) -> NDArray[np.float64]:
    """Inverse of one ``(4, 4)`` rigid transform, exact in structure (Rᵀ, -Rᵀt)."""
    out = np.eye(4)
    out[:3, :3] = pose[:3, :3].T
    out[:3, 3] = -pose[:3, :3].T @ pose[:3, 3]
    return out


def read_poses(path: str | Path) -> NDArray[np.float64]:
    """Read a poses file: line i holds the 12 row-major numbers of the top 3×4 of frame i's pose.

    Returns
    -------
    ndarray
        ``(F, 4, 4)`` float64.

    Raises
    ------
    InputError
        Missing or empty file, a line without exactly 12 numbers, a non-number or NaN/inf, or a line
        whose rotation is not orthonormal with determinant +1 (within :data:`RIGID_TOLERANCE`); a
        non-rigid pose would silently scale or shear every ego-motion compensation.
    """
    path = Path(path)
    lines = split_lines(path, read_text(path), (12,), POSE_COLUMNS,
                        "12 space-separated numbers (row-major top 3×4 of the pose)")
    poses = _homogeneous(lines.floats(range(12)).reshape(-1, 3, 4))
    rot = poses[:, :3, :3]
    with np.errstate(all="ignore"):  # huge entries overflow to inf/NaN here, and fail the test below
        gram_error = np.abs(np.swapaxes(rot, 1, 2) @ rot - np.eye(3)).max(axis=(1, 2))
        det = np.linalg.det(rot)
    # Written as "not within tolerance" so that a NaN (inf - inf of huge entries) is not rigid either.
    bad = ~((gram_error <= RIGID_TOLERANCE) & (np.abs(det - 1) <= RIGID_TOLERANCE))
    if bad.any():
        row = int(np.argmax(bad))
        raise lines.error(row, f"expected a rigid transform (orthonormal rotation, det +1), "
                               f"got |RᵀR - I| = {gram_error[row]:.2g}, det = {det[row]:.6g}")
    return poses


def oxts_to_poses(oxts: NDArray[np.float64]) -> NDArray[np.float64]:
    """The devkit's ``convertOxtsToPose`` on ``(F, ≥6)`` lat, lon, alt, roll, pitch, yaw rows.

    Returns ``(F, 4, 4)`` poses of the IMU in the frame-0 IMU frame (pose 0 is the identity).
    """
    oxts = np.asarray(oxts, dtype=np.float64)
    lat, lon, alt, roll, pitch, yaw = oxts[:, :6].T
    scale = np.cos(lat[0] * np.pi / 180.0)
    tx = scale * lon * np.pi * EARTH_RADIUS / 180.0
    ty = scale * EARTH_RADIUS * np.log(np.tan((90.0 + lat) * np.pi / 360.0))
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    # R = Rz(yaw) · Ry(pitch) · Rx(roll), written out.
    rot = np.empty((len(oxts), 3, 3))
    rot[:, 0, 0] = cy * cp
    rot[:, 0, 1] = cy * sp * sr - sy * cr
    rot[:, 0, 2] = cy * sp * cr + sy * sr
    rot[:, 1, 0] = sy * cp
    rot[:, 1, 1] = sy * sp * sr + cy * cr
    rot[:, 1, 2] = sy * sp * cr - cy * sr
    rot[:, 2, 0] = -sp
    rot[:, 2, 1] = cp * sr
    rot[:, 2, 2] = cp * cr
    poses = np.zeros((len(oxts), 4, 4))
    poses[:, :3, :3] = rot
    # Subtracting frame 0's position first is the same product inv(pose_0)·pose_i, but avoids the
    # cancellation of Mercator coordinates of order 10⁶ m (frame 0 comes out exactly at the origin).
    translation = np.column_stack([tx, ty, alt])
    poses[:, :3, 3] = translation - translation[0]
    poses[:, 3, 3] = 1.0
    return _rigid_inverse(poses[0]) @ poses


def read_oxts(path: str | Path) -> NDArray[np.float64]:
    """Read a raw OXTS file (30 numbers per line) and convert it to poses with :func:`oxts_to_poses`.

    Raises
    ------
    InputError
        Missing or empty file, a line without 30 numbers, a non-number or NaN/inf, a latitude
        outside (-90°, 90°) (the Mercator projection is undefined there), a longitude outside
        [-180°, 180°], or values whose pose overflows (e.g. an altitude of 1e308 m).
    """
    path = Path(path)
    lines = split_lines(path, read_text(path), (30,), OXTS_COLUMNS,
                        "30 space-separated OXTS numbers (lat lon alt roll pitch yaw vn ve ...)")
    values = lines.floats(range(30))
    lat, lon = values[:, 0], values[:, 1]
    for bad, expected, column in ((np.abs(lat) >= 90, "a latitude in (-90, 90) degrees", lat),
                                  (np.abs(lon) > 180, "a longitude in [-180, 180] degrees", lon)):
        if bad.any():
            row = int(np.argmax(bad))
            raise lines.error(row, f"expected {expected}, got {column[row]}")
    with np.errstate(all="ignore"):  # checked right below, on the line that caused it
        poses = oxts_to_poses(values)
    bad = ~np.isfinite(poses).all(axis=(1, 2))
    if bad.any():
        row = int(np.argmax(bad))
        raise lines.error(row, f"expected lat, lon, alt, roll, pitch, yaw giving a finite pose (relative to "
                               f"line {lines.line[0]}), got {values[row, :6].tolist()}")
    return poses


def oxts_path(root: str | Path, sequence: int) -> Path:
    """``root/training/oxts/NNNN.txt``."""
    return Path(root) / "training" / "oxts" / f"{sequence:04d}.txt"


def poses_path(root: str | Path, sequence: int) -> Path:
    """``root/training/poses/NNNN.txt``."""
    return Path(root) / "training" / "poses" / f"{sequence:04d}.txt"


def ego_poses_path(root: str | Path, sequence: int) -> Path:
    """The file :func:`load_ego_poses` reads: raw OXTS if present, else the poses file.

    Lets a caller report which source the ego motion came from without reading it twice.

    Raises
    ------
    InputError
        Neither file exists (the message lists both paths).
    """
    raw, derived = oxts_path(root, sequence), poses_path(root, sequence)
    if raw.is_file():
        return raw
    if derived.is_file():
        return derived
    raise InputError(Path(root), f"no ego poses for sequence {sequence:04d}: expected {raw} or {derived}")


def load_ego_poses(root: str | Path, sequence: int) -> NDArray[np.float64]:
    """``(F, 4, 4)`` ego poses of ``sequence``: from raw OXTS if present, else from the poses file.

    Raises
    ------
    InputError
        Neither file exists (the message lists both paths), or the chosen file is malformed.
    """
    path = ego_poses_path(root, sequence)
    return read_oxts(path) if path.parent.name == "oxts" else read_poses(path)
