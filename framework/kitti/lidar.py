"""Velodyne sweeps of a KITTI tree (``training/velodyne/NNNN/NNNNNN.bin``, or ``NNNNNN.bin.xz``).

Each file is a flat float32 array of points (x, y, z, reflectance) in the velodyne frame, 16 bytes
per point, no header. A size that is not a multiple of 16 means a truncated download; reading it
anyway would shift every later value into the wrong column, so it is an error.

Why ``.bin.xz`` too: the embedded real sweeps of sequence 0000 (147 MB as ``.bin``) ship xz-compressed
(38 %, lossless: the decompressed bytes are the original ``.bin``), so that a fresh clone has real
tracking lidar. A ``.bin`` beside a ``.bin.xz`` wins; a KITTI download needs no change.
"""

from __future__ import annotations

import lzma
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


#: Suffix of an xz-compressed sweep (the embedded sweeps); its decompressed bytes are the ``.bin``.
COMPRESSED_SUFFIX = ".bin.xz"


def sweep_names(frame: int) -> tuple[str, str]:
    """File names a sweep of ``frame`` may have, the preferred first: ``NNNNNN.bin``, ``NNNNNN.bin.xz``."""
    return f"{frame:06d}.bin", f"{frame:06d}{COMPRESSED_SUFFIX}"


def velodyne_path(root: str | Path, sequence: int, frame: int) -> Path:
    """``root/training/velodyne/NNNN/NNNNNN.bin`` of one tracking frame (``.bin.xz`` when only that exists)."""
    folder = Path(root) / "training" / "velodyne" / f"{sequence:04d}"
    plain, compressed = (folder / name for name in sweep_names(frame))
    return compressed if not plain.exists() and compressed.exists() else plain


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
    if path.name.endswith(COMPRESSED_SUFFIX):
        if size == 0:
            raise InputError(path, "expected an xz-compressed velodyne sweep, got an empty file")
        return size  # the point count is known once decompressed (read_velodyne)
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
    if record:
        record_input(path, data)
    if path.name.endswith(COMPRESSED_SUFFIX):
        data = _decompressed(path, data)
    points = np.frombuffer(data, dtype="<f4").reshape(-1, 4).astype(np.float32)
    if not np.isfinite(points).all():  # one pass over the buffer; the per-point pass only to name the point
        bad = ~np.isfinite(points).all(axis=1)
        raise InputError(path, f"expected finite point coordinates, point {int(np.argmax(bad))} has NaN or inf")
    return points


def _decompressed(path: Path, data: bytes) -> bytes:
    """The ``.bin`` bytes of an xz-compressed sweep, bounded by :data:`MAX_SWEEP_BYTES` (no xz bomb)."""
    decompressor = lzma.LZMADecompressor(format=lzma.FORMAT_XZ)
    try:
        raw = decompressor.decompress(data, max_length=MAX_SWEEP_BYTES + 1)
    except lzma.LZMAError as err:
        raise InputError(path, f"expected an xz-compressed velodyne sweep, cannot decompress it ({err})") from None
    if len(raw) > MAX_SWEEP_BYTES:
        raise InputError(path, f"decompresses to more than {MAX_SWEEP_BYTES >> 20} MB; {_SWEEP_LIMIT_WHY}")
    if not decompressor.eof:
        raise InputError(path, "expected a complete xz stream, the file is truncated")
    if not raw or len(raw) % POINT_BYTES:
        raise InputError(path, f"expected a non-empty float32 N×4 point file once decompressed (size a multiple of "
                               f"{POINT_BYTES} bytes), got {len(raw)} bytes")
    return raw
