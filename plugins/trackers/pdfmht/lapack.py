"""``np.linalg.cholesky`` and ``np.linalg.solve`` for numba kernels, into caller-owned scratch (issue 17).

Why: the association cost factorises one 5 × 5 matrix and solves one system per ungated
(object, detection) pair, a dozen per frame. Inside numba each ``np.linalg`` call allocates its
copies (the input's, the right-hand side's, the pivots') and checks its input, which for a 5 × 5
matrix costs more than LAPACK itself. These kernels make the *same* LAPACK calls (``dpotrf`` with
the same triangle flag, ``dgesv`` on the same Fortran-ordered copy) on buffers the caller allocates
once per kernel call, so every result is bit for bit numba's: only the allocations go.

They use numba's own LAPACK bindings (``numba.np.linalg._LAPACK``, what ``np.linalg`` compiles to);
``tests/trackers/pdfmht/test_lapack.py`` pins the equality with ``np.linalg`` inside numba.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numba.np.linalg import _LAPACK, F_INT_nptype, ensure_lapack
from numpy.typing import NDArray

ensure_lapack()
_POTRF = _LAPACK().numba_xxpotrf(types.float64)
_GESV = _LAPACK().numba_xgesv(types.float64)
_KIND = ord("d")
_UPPER = ord("U")
#: LAPACK's integer type (numba's ``F_INT_nptype``): the dtype of the pivots.
F_INT = F_INT_nptype


@njit(cache=True)
def cholesky_into(a: NDArray, out: NDArray) -> None:
    """``out (n, n)`` ← ``np.linalg.cholesky(a)`` (lower, C order) for a C-ordered ``a``; ``a`` is not changed.

    numba's cholesky hands the C-ordered copy to ``dpotrf`` as the upper triangle of its
    Fortran-ordered transpose, then zeroes the other triangle: the same here.
    """
    n = a.shape[0]
    for i in range(n):
        for j in range(n):
            out[i, j] = a[i, j]
    r = _POTRF(_KIND, _UPPER, n, out.ctypes, n)
    if r != 0:
        raise np.linalg.LinAlgError("Matrix is not positive definite.")
    for i in range(n):
        for j in range(i + 1, n):
            out[i, j] = 0.0


@njit(cache=True)
def solve_into(a: NDArray, b: NDArray, work: NDArray, pivots: NDArray, out: NDArray) -> None:
    """``out`` ← ``np.linalg.solve(a, b)`` for ``a (n, n)`` and ``b (n, k)``, written transposed: ``out (k, n)``.

    ``out`` is the Fortran-ordered ``(n, k)`` solution LAPACK writes, i.e. ``X.T`` in C order (for
    ``k = 1``, the solution vector as ``out[0]``). ``work (n, n)`` and ``pivots (n,)`` of :data:`F_INT`
    are scratch. Non-finite input raises as ``np.linalg.solve`` does.
    """
    n, k = b.shape
    for i in range(n):
        for j in range(n):
            if not math.isfinite(a[i, j]):
                raise np.linalg.LinAlgError("Array must not contain infs or NaNs.")
            work[j, i] = a[i, j]  # Fortran order
    for i in range(n):
        for j in range(k):
            if not math.isfinite(b[i, j]):
                raise np.linalg.LinAlgError("Array must not contain infs or NaNs.")
            out[j, i] = b[i, j]
    r = _GESV(_KIND, n, k, work.ctypes, n, pivots.ctypes, out.ctypes, n)
    if r != 0:
        raise np.linalg.LinAlgError("Matrix is singular to machine precision.")


@njit(cache=True)
def solve_vector_into(a: NDArray, b: NDArray, work: NDArray, pivots: NDArray, out: NDArray) -> None:
    """``out (n,)`` ← ``np.linalg.solve(a, b)`` for a vector ``b (n,)`` (:func:`solve_into` with one column)."""
    n = b.shape[0]
    for i in range(n):
        for j in range(n):
            if not math.isfinite(a[i, j]):
                raise np.linalg.LinAlgError("Array must not contain infs or NaNs.")
            work[j, i] = a[i, j]
    for i in range(n):
        if not math.isfinite(b[i]):
            raise np.linalg.LinAlgError("Array must not contain infs or NaNs.")
        out[i] = b[i]
    r = _GESV(_KIND, n, 1, work.ctypes, n, pivots.ctypes, out.ctypes, n)
    if r != 0:
        raise np.linalg.LinAlgError("Matrix is singular to machine precision.")
