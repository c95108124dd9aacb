"""Velodyne sweeps of a full KITTI download (``training/velodyne/NNNN/NNNNNN.bin``).

Each file is a flat float32 array of points (x, y, z, reflectance) in the velodyne frame, 16 bytes
per point, no header. A size that is not a multiple of 16 means a truncated download; reading it
anyway would shift every later value into the wrong column, so it is an error.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from framework.errors import InputError

#: Bytes per velodyne point: four little-endian float32 values.
POINT_BYTES = 16


def velodyne_path(root: str | Path, sequence: int, frame: int) -> Path:
    """``root/training/velodyne/NNNN/NNNNNN.bin`` of one tracking frame."""
    return Path(root) / "training" / "velodyne" / f"{sequence:04d}" / f"{frame:06d}.bin"


def read_velodyne(path: str | Path) -> NDArray[np.float32]:
    """Read one sweep as ``(M, 4)`` float32 (x, y, z, reflectance).

    Raises
    ------
    InputError
        Missing file, an empty file, a byte size that is not a multiple of 16 (the message gives the
        size), or a NaN/inf coordinate (the message gives the point index).
    """
    path = Path(path)
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise InputError(path, "file not found") from None
    except OSError as err:  # e.g. a parent that is a file, or no permission
        raise InputError(path, f"cannot read file ({err.strerror})") from None
    if not path.is_file():
        raise InputError(path, "expected a velodyne .bin file, found a directory")
    if size == 0 or size % POINT_BYTES:
        raise InputError(path, f"expected a non-empty float32 N×4 point file (size a multiple of {POINT_BYTES} "
                               f"bytes), got {size} bytes")
    try:
        points = np.fromfile(path, dtype="<f4").reshape(-1, 4).astype(np.float32, copy=False)
    except OSError as err:
        raise InputError(path, f"cannot read file ({err})") from None
    bad = ~np.isfinite(points).all(axis=1)
    if bad.any():
        raise InputError(path, f"expected finite point coordinates, point {int(np.argmax(bad))} has NaN or inf")
    return points
