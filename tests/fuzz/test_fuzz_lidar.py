"""Fuzzing the velodyne reader: real sweeps (``data/kitti_object``) cut, padded, poisoned and replaced."""

from __future__ import annotations

import struct

import numpy as np
from fuzz_support import KITTI_OBJECT, Blob, call, check_error, check_missing_and_directory, fuzz_pair, scratch_dir
from hypothesis import strategies as st

from framework.kitti.lidar import POINT_BYTES, read_velodyne

SWEEPS = [np.fromfile(p, dtype="<f4") for p in sorted((KITTI_OBJECT / "training" / "velodyne").glob("*.bin"))]

#: float32 bit patterns: NaNs (quiet, signalling, negative), infinities, the largest finite, denormals.
SPECIAL = (b"\x00\x00\xc0\x7f", b"\x01\x00\x80\x7f", b"\x00\x00\xc0\xff", b"\x00\x00\x80\x7f", b"\x00\x00\x80\xff",
           struct.pack("<f", 3.4028235e38), struct.pack("<f", -3.4028235e38), b"\x01\x00\x00\x00", b"\x00" * 4)


@st.composite
def sweeps(draw: st.DrawFn) -> Blob:
    """A mutated sweep: a prefix of real points, then byte-level damage."""
    index = draw(st.integers(0, len(SWEEPS) - 1))
    points = SWEEPS[index]
    n = draw(st.one_of(st.integers(0, 50), st.integers(0, 3000), st.just(len(points) // 4)))
    data = bytearray(points[:4 * n].tobytes())
    notes = [f"sweep {index:06d}, {n} points"]
    for _ in range(draw(st.integers(0, 3))):
        op = draw(st.sampled_from(("special", "special", "cut", "pad", "flip", "random", "header", "text")))
        notes.append(op)
        if op == "special" and len(data) >= 4:
            at = 4 * draw(st.integers(0, len(data) // 4 - 1))
            data[at:at + 4] = draw(st.sampled_from(SPECIAL))
        elif op == "cut":
            del data[draw(st.integers(0, len(data))):]
        elif op == "pad":
            data += draw(st.binary(min_size=1, max_size=2 * POINT_BYTES))
        elif op == "flip" and data:
            at = draw(st.integers(0, len(data) - 1))
            data[at] ^= 1 << draw(st.integers(0, 7))
        elif op == "random":
            data = bytearray(draw(st.binary(max_size=20 * POINT_BYTES)))
        elif op == "header":  # e.g. a .npy written where a raw .bin belongs
            data = bytearray(b"\x93NUMPY\x01\x00v\x00{'descr': '<f4', 'fortran_order': False, 'shape': (4,), }") + data
        elif op == "text":
            data = bytearray(b"1.0 2.0 3.0 0.5\n" * draw(st.integers(0, 8)))
    return Blob(bytes(data), tuple(notes))


def _sweep(blob: Blob) -> None:
    data = blob.data
    with scratch_dir() as root:
        path = root / "000042.bin"
        path.write_bytes(data)
        points, error = call("velodyne .bin", lambda: read_velodyne(path))
        if error is not None:
            check_error(error, path, file_level=("expected", "not found", "cannot read"))
            return
        # Parsed: exactly the file's float32 values, four per point, all finite.
        assert len(data) % POINT_BYTES == 0 and len(data) > 0
        assert points.dtype == np.float32 and points.shape == (len(data) // POINT_BYTES, 4)
        assert np.isfinite(points).all()
        np.testing.assert_array_equal(points.reshape(-1), np.frombuffer(data, dtype="<f4"))


test_velodyne_fuzz_fast, test_velodyne_fuzz = fuzz_pair(_sweep, [sweeps()], 40, 1000)


def test_velodyne_missing_file_and_directory() -> None:
    check_missing_and_directory("velodyne .bin", read_velodyne, "000042.bin")


def test_velodyne_under_a_file_is_one_error() -> None:
    """``<file>/000000.bin`` (a parent that is a file) used to escape as a bare NotADirectoryError."""
    with scratch_dir() as root:
        (root / "velodyne").write_text("not a folder")
        path = root / "velodyne" / "000000.bin"
        _, error = call("velodyne .bin", lambda: read_velodyne(path))
        assert error is not None
        check_error(error, path)
