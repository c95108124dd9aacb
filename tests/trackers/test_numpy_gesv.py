"""NumPy's ``dgesv`` called from numba gives ``np.linalg.solve`` and ``np.linalg.inv`` bit for bit.

Why: the AB3DMOT gain is solved in a kernel through :mod:`plugins.trackers.numpy_gesv`; a different
LAPACK (numba's own ``np.linalg.solve`` uses SciPy's) rounds differently and would change tracks.
"""

from __future__ import annotations

import ctypes

import numpy as np
import pytest

from plugins.trackers import numpy_gesv


def system(rng: np.random.Generator, n: int, k: int) -> tuple[np.ndarray, np.ndarray]:
    return rng.normal(size=(n, n)) * rng.uniform(0.1, 30), rng.normal(size=(n, k))


@pytest.mark.parametrize("seed", range(5))
def test_solve_and_inv_equal_numpy(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(100):
        a, b = system(rng, int(rng.integers(1, 11)), int(rng.integers(1, 12)))
        assert np.array_equal(numpy_gesv.solve(a, b), np.linalg.solve(a, b))
        assert np.array_equal(numpy_gesv.inv(a), np.linalg.inv(a))


def test_kalman_gain_shapes_equal_batched_numpy() -> None:
    """The AB3DMOT case: S = P[:7, :7] + I against H P, batched in NumPy, one by one here."""
    rng = np.random.default_rng(9)
    m = rng.normal(size=(50, 10, 10)) * rng.uniform(0.1, 30, (50, 1, 1))
    P = m @ m.transpose(0, 2, 1) + np.eye(10)
    S, HP = P[:, :7, :7] + np.eye(7), P[:, :7, :]
    want = np.linalg.solve(S, HP)
    assert all(np.array_equal(numpy_gesv.solve(S[i], HP[i]), want[i]) for i in range(50))


def test_singular_matrix_raises_like_numpy() -> None:
    with pytest.raises(np.linalg.LinAlgError, match="Singular matrix"):
        numpy_gesv.solve(np.zeros((3, 3)), np.ones((3, 1)))


def _call(function: object, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, int]:
    """``dgesv`` through its C interface on Fortran copies of ``a`` and ``b``; returns X and info."""
    a_f, b_f = np.array(a, order="F"), np.array(b, order="F")     # copies: dgesv overwrites both
    ints = [ctypes.c_int64(v) for v in (len(a), b.shape[1], len(a), len(a), 0)]
    pivots = np.zeros(len(a), np.int64)
    double_p, int_p = ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int64)
    function(ctypes.byref(ints[0]), ctypes.byref(ints[1]), a_f.ctypes.data_as(double_p), ctypes.byref(ints[2]),
             pivots.ctypes.data_as(int_p), b_f.ctypes.data_as(double_p), ctypes.byref(ints[3]), ctypes.byref(ints[4]))
    return b_f, ints[4].value


def test_fallback_callback_equals_numpy_and_reports_singularity() -> None:
    rng = np.random.default_rng(4)
    for _ in range(50):
        a, b = system(rng, int(rng.integers(1, 9)), int(rng.integers(1, 11)))
        x, info = _call(numpy_gesv.numpy_solve_callback, a, b)
        assert info == 0 and np.array_equal(x, np.linalg.solve(a, b))
    assert _call(numpy_gesv.numpy_solve_callback, np.zeros((2, 2)), np.ones((2, 1)))[1] == 1


@pytest.mark.skipif(numpy_gesv.numpy_dgesv_address() is None, reason="NumPy without the wheels' scipy-openblas64")
def test_native_symbol_is_numpys_dgesv() -> None:
    assert numpy_gesv.NATIVE
    native = numpy_gesv._DGESV_TYPE(numpy_gesv.numpy_dgesv_address())
    rng = np.random.default_rng(5)
    a, b = system(rng, 7, 10)
    x, info = _call(native, a, b)
    assert info == 0 and np.array_equal(x, np.linalg.solve(a, b))
