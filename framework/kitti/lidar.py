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
from framework.inputs import record_input
from framework.kitti.parsing import input_size

#: Bytes per velodyne point: four little-endian float32 values.
POINT_BYTES = 16

#: Largest sweep read. A full HDL-64E sweep is about 120,000 points, 2 MB; 64 MB (4 million points)
#: leaves room for denser or merged sweeps, and refuses a wrong file (a video, a disk image) before
#: it is pulled into memory once as bytes and once more as a float32 copy.
MAX_SWEEP_BYTES = 64 * 2**20

_SWEEP_LIMIT_WHY = "expected one lidar sweep; a full HDL-64E sweep is about 2 MB"


def velodyne_path(root: str | Path, sequence: int, frame: int) -> Path:
    """``root/training/velodyne/NNNN/NNNNNN.bin`` of one tracking frame."""
    return Path(root) / "training" / "velodyne" / f"{sequence:04d}" / f"{frame:06d}.bin"


def sweep_size(path: str | Path) -> int:
    """Byte size of a velodyne sweep, checked without reading it (what ``mode=check`` can afford per sweep).

    Raises
    ------
    InputError
        Missing file or broken symlink, a symlink loop or unreadable path, a directory, a size over
        :data:`MAX_SWEEP_BYTES`, an empty file or a size that is not a multiple of 16 (the message gives
        the size).
    """
    path = Path(path)
    size = input_size(path, MAX_SWEEP_BYTES, "velodyne sweeps", _SWEEP_LIMIT_WHY)
    if size == 0 or size % POINT_BYTES:
        raise InputError(path, f"expected a non-empty float32 N×4 point file (size a multiple of {POINT_BYTES} "
                               f"bytes), got {size} bytes")
    return size


def read_velodyne(path: str | Path, record: bool = True) -> NDArray[np.float32]:
    """Read one sweep as ``(M, 4)`` float32 (x, y, z, reflectance).

    ``record=False`` keeps the sweep out of the run's input ledger (:mod:`framework.inputs`): the
    simulated-lidar cache verifies its sweeps against its own manifest instead.

    Raises
    ------
    InputError
        Everything :func:`sweep_size` refuses (checked before reading), or a NaN/inf coordinate (the
        message gives the point index).
    """
    path = Path(path)
    size = sweep_size(path)
    try:
        with path.open("rb") as handle:
            data = handle.read(size + 1)  # bounded: the file may have changed since the stat
    except OSError as err:
        raise InputError(path, f"cannot read file ({err.strerror})") from None
    if len(data) != size:
        raise InputError(path, f"expected {size} bytes (its size a moment before), read {len(data)}: the file changed "
                               "while being read")
    points = np.frombuffer(data, dtype="<f4").reshape(-1, 4).astype(np.float32)
    if record:
        record_input(path, data)
    bad = ~np.isfinite(points).all(axis=1)
    if bad.any():
        raise InputError(path, f"expected finite point coordinates, point {int(np.argmax(bad))} has NaN or inf")
    return points
