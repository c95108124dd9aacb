"""Fuzzing the VoxelJones model loader: the authors' BT630 file with arrays dropped, reshaped, retyped,
poisoned, and the zip itself cut or corrupted."""

from __future__ import annotations

import io
import pickle
import zipfile

import numpy as np
import pytest
from fuzz_support import REPO, Blob, call, check_error, check_missing_and_directory, fuzz_pair, scratch_dir
from hypothesis import strategies as st

from plugins.detectors.voxeljones.model import ANCHOR_U, ANCHOR_V, ANCHOR_Z, N_NODES, Cascade, load_model

with np.load(REPO / "data" / "voxeljones" / "BT630.npz") as _model:
    BT630 = {key: _model[key] for key in _model.files}

VALUES = (-1, 0, 1, 2, 7, 20, 32, 47, 48, 49, 2**31, -(2**31), 2**62)
FLOATS = (np.nan, np.inf, -np.inf, 1e308, -1e308, 1e-320, 0.0)


def _array_op(draw: st.DrawFn, array: np.ndarray) -> np.ndarray:
    with np.errstate(all="ignore"):  # casts of 1e308 to float16 and the like are the point here
        return _mutate_array(draw, array)


def _mutate_array(draw: st.DrawFn, array: np.ndarray) -> np.ndarray:
    op = draw(st.sampled_from(("value", "value", "swap lo hi", "dtype", "slice", "axis", "transpose", "empty",
                               "scalar", "strings", "bools")))
    out = np.array(array, copy=True)
    if out.dtype.kind not in "biufc":  # e.g. the string of an "extra" key: leave it
        return out
    if op == "value" and out.size:
        index = tuple(draw(st.integers(0, d - 1)) for d in out.shape)
        if out.dtype.kind == "f":
            out[index] = draw(st.sampled_from(FLOATS))
        else:
            out = out.astype(np.int64)
            out[index] = draw(st.sampled_from(VALUES))
    elif op == "swap lo hi" and out.ndim == 3 and out.shape[-1] == 6:
        t, n = draw(st.integers(0, out.shape[0] - 1)), draw(st.integers(0, out.shape[1] - 1))
        out[t, n] = np.concatenate([out[t, n, 3:], out[t, n, :3]])
    elif op == "dtype":
        out = out.astype(draw(st.sampled_from((np.float32, np.float16, np.int8, np.uint8, np.uint64, np.complex64,
                                               np.int32, np.float64))))
    elif op == "slice" and out.ndim:
        axis = draw(st.integers(0, out.ndim - 1))
        out = np.take(out, np.arange(draw(st.integers(0, out.shape[axis]))), axis=axis)
    elif op == "axis":
        out = out[..., None] if draw(st.booleans()) else out.reshape(-1)
    elif op == "transpose":
        out = out.T
    elif op == "empty":
        out = np.zeros((0, *out.shape[1:]), out.dtype)
    elif op == "scalar":
        out = np.asarray(draw(st.sampled_from((3, 3.5, np.nan))))
    elif op == "strings":
        out = out.astype(str)
    elif op == "bools":
        out = out.astype(bool)
    return out


@st.composite
def model_files(draw: st.DrawFn) -> Blob:
    arrays = dict(BT630)
    notes = []
    for _ in range(draw(st.integers(0, 3))):
        op = draw(st.sampled_from(("array", "array", "array", "drop", "rename", "n_coarse", "extra")))
        notes.append(op)
        if op == "array":
            key = draw(st.sampled_from(sorted(arrays) or ["splits"]))
            if key in arrays:
                arrays[key] = _array_op(draw, arrays[key])
        elif op == "drop" and arrays:
            del arrays[draw(st.sampled_from(sorted(arrays)))]
        elif op == "rename" and arrays:
            key = draw(st.sampled_from(sorted(arrays)))
            arrays[draw(st.sampled_from(("Splits", "leaves ", "splits.npy", "x")))] = arrays.pop(key)
        elif op == "n_coarse":
            arrays["n_coarse"] = np.asarray(draw(st.sampled_from(
                (0, 1, 5, 10, 29, 30, 31, -1, 2**40, 3.0, 3.7, np.nan, True, "10", [10], [10, 20], [[3]]))))
        elif op == "extra":
            arrays["comment"] = np.asarray("trained by me")
    buffer = io.BytesIO()
    np.savez(buffer, **arrays) if draw(st.booleans()) else np.savez_compressed(buffer, **arrays)
    data = bytearray(buffer.getvalue())
    byte_op = draw(st.sampled_from(("none",) * 8 + ("cut", "flip", "random", "npy", "pickle", "empty")))
    notes.append(byte_op)
    notes.append(", ".join(f"{k}: {v.dtype}{v.shape}" for k, v in arrays.items()))
    if byte_op == "cut":
        del data[draw(st.integers(0, len(data))):]
    elif byte_op == "flip" and data:
        at = draw(st.integers(0, len(data) - 1))
        data[at] ^= 1 << draw(st.integers(0, 7))
    elif byte_op == "random":
        data = bytearray(draw(st.binary(max_size=200)))
    elif byte_op == "npy":
        one = io.BytesIO()
        np.save(one, BT630["splits"])
        data = bytearray(one.getvalue())
    elif byte_op == "pickle":
        data = bytearray(pickle.dumps(BT630))
    elif byte_op == "empty":
        data = bytearray()
    return Blob(bytes(data), tuple(notes))


def sane(cascade: Cascade) -> None:
    t = cascade.n_trees
    assert cascade.boxes.shape == (t, N_NODES, 6) and cascade.leaves.shape == (t, 8)
    assert cascade.thresholds.shape == (t,) and cascade.grid_boxes.shape == (4, t, N_NODES, 6)
    assert np.isfinite(cascade.leaves).all() and np.isfinite(cascade.thresholds).all()
    lo, hi = cascade.boxes[..., :3], cascade.boxes[..., 3:]
    assert np.all(lo >= 0) and np.all(lo <= hi) and np.all(hi <= [ANCHOR_U, ANCHOR_V, ANCHOR_Z])
    assert isinstance(cascade.n_coarse, int) and 1 <= cascade.n_coarse < t


def _model(blob: Blob) -> None:
    with scratch_dir() as root:
        path = root / "model.npz"
        path.write_bytes(blob.data)
        cascade, error = call("VoxelJones model (.npz)", lambda: load_model(path))
        if error is not None:
            check_error(error, path, file_level=("",))  # a model file has no lines
        else:
            sane(cascade)


def _npy() -> Blob:
    """A lone .npy where the npz belongs: its message used to be NumPy's TypeError about context managers."""
    one = io.BytesIO()
    np.save(one, BT630["splits"])
    return Blob(one.getvalue(), ("npy",))


test_model_fuzz_fast, test_model_fuzz = fuzz_pair(_model, [model_files()], 30, 800, [(_npy(),)])


def test_model_missing_file_and_directory() -> None:
    check_missing_and_directory("VoxelJones model (.npz)", load_model, "model.npz", file_level=("not found",))


@pytest.mark.parametrize("n_coarse", [[10, 20], 3.7, "10", np.nan])
def test_model_n_coarse_must_be_one_integer(n_coarse: object) -> None:
    """``n_coarse`` of the wrong shape or type used to escape as a bare TypeError/ValueError from ``int()``."""
    with scratch_dir() as root:
        path = root / "model.npz"
        np.savez(path, **BT630, n_coarse=np.asarray(n_coarse))
        _, error = call("VoxelJones model (.npz)", lambda: load_model(path))
        assert error is not None and "n_coarse" in str(error)
        check_error(error, path, file_level=("",))


def test_model_zip_members_are_checked() -> None:
    """The embedded model is a plain npz of splits and leaves (what the fuzzing above starts from)."""
    with zipfile.ZipFile(REPO / "data" / "voxeljones" / "BT630.npz") as archive:
        assert sorted(archive.namelist()) == ["leaves.npy", "splits.npy"]
    sane(load_model(REPO / "data" / "voxeljones" / "BT630.npz"))
