"""NumPy's own LAPACK ``dgesv``, callable from numba kernels: ``np.linalg.solve`` / ``inv`` bit for bit.

Why: AB3DMOT's Kalman gain is a 7×7 solve per matched track, and 2019's prediction inverts the ego
step. ``np.linalg.solve`` called from Python costs a few microseconds of wrapper per frame and splits
the frame's kernels in two. numba's own ``np.linalg.solve`` is no substitute: it calls SciPy's
LAPACK, a different OpenBLAS build, whose results differ in the last bits. NumPy's ``solve`` and
``inv`` copy their operands into Fortran order and call ``dgesv`` (``inv`` with the identity as
right-hand side); :func:`solve_fortran` makes that same call on the same library, so the results are
the same bits (pinned by tests/trackers/test_numpy_gesv.py).

How: the address of the ``dgesv`` that ``numpy.linalg`` links (``scipy_dgesv_64_`` of the
scipy-openblas64 in NumPy's wheels, 64-bit integers) is registered with LLVM under a fixed name
(:data:`SYMBOL`), and the kernels call it as a :class:`numba.types.ExternalFunction`; compiled code
refers to the name only, so ``cache=True`` keeps working. With another NumPy build (no such symbol,
e.g. MKL or 32-bit-integer LAPACK) the name is bound instead to a ctypes callback that runs
``np.linalg.solve`` itself: the same bits, only slower.
"""

from __future__ import annotations

import ctypes

import llvmlite.binding as llvm
import numba as nb
import numpy as np
from numba import types
from numpy.typing import NDArray

#: The name the kernels call; bound to NumPy's ``dgesv`` (or the fallback) when this module is imported.
SYMBOL = "persistbench_numpy_dgesv"
#: The symbol of NumPy's LAPACK in its official wheels (scipy-openblas64: prefix ``scipy_``, 64-bit integers).
NUMPY_WHEEL_DGESV = "scipy_dgesv_64_"

_INT_P, _DOUBLE_P = ctypes.POINTER(ctypes.c_int64), ctypes.POINTER(ctypes.c_double)
_DGESV_TYPE = ctypes.CFUNCTYPE(None, _INT_P, _INT_P, _DOUBLE_P, _INT_P, _INT_P, _DOUBLE_P, _INT_P, _INT_P)


def numpy_dgesv_address() -> int | None:
    """Address of the ``dgesv`` ``numpy.linalg`` calls, or None when it is not the wheels' scipy-openblas64.

    Looked up through ``numpy.linalg``'s extension module, so the symbol found is the one it links.
    """
    from numpy.linalg import _umath_linalg

    try:
        function = getattr(ctypes.CDLL(_umath_linalg.__file__), NUMPY_WHEEL_DGESV)
    except (OSError, AttributeError):
        return None
    return ctypes.cast(function, ctypes.c_void_p).value


@_DGESV_TYPE
def numpy_solve_callback(n, nrhs, a, lda, ipiv, b, ldb, info) -> None:
    """``dgesv``'s interface done by ``np.linalg.solve`` (which makes the same LAPACK call): the fallback.

    The pivots are not returned (no caller reads them); ``info`` is 1 for a singular matrix.
    """
    size, rhs = n[0], nrhs[0]
    matrix = np.ctypeslib.as_array(a, (size * lda[0],)).reshape((lda[0], size), order="F")[:size]
    right = np.ctypeslib.as_array(b, (rhs * ldb[0],)).reshape((ldb[0], rhs), order="F")[:size]
    try:
        right[...] = np.linalg.solve(matrix, right)
        info[0] = 0
    except np.linalg.LinAlgError:
        info[0] = 1


def _bind() -> bool:
    """Register :data:`SYMBOL` with LLVM; True when it is NumPy's ``dgesv`` itself (not the fallback)."""
    address = numpy_dgesv_address()
    native = address is not None
    if not native:
        address = ctypes.cast(numpy_solve_callback, ctypes.c_void_p).value
    llvm.add_symbol(SYMBOL, address)
    return native


#: Whether the kernels call NumPy's ``dgesv`` directly (else the slower, equally exact fallback).
NATIVE = _bind()

_int_p, _double_p = types.CPointer(types.int64), types.CPointer(types.float64)
_dgesv = types.ExternalFunction(SYMBOL, types.void(_int_p, _int_p, _double_p, _int_p, _int_p, _double_p, _int_p,
                                                   _int_p))


@nb.njit(cache=True)
def solve_fortran(a_t: NDArray, b_t: NDArray, work: NDArray, pivots: NDArray) -> None:
    """In place: ``b_t`` becomes ``Xᵀ`` for ``A X = B``, given ``a_t = Aᵀ`` and ``b_t = Bᵀ`` (C-contiguous).

    A C-contiguous transpose is the Fortran-order matrix ``dgesv`` reads, so nothing is copied.
    ``a_t`` is overwritten by the LU factors. ``work`` is an int64 array of at least 5 elements and
    ``pivots`` one of at least ``n`` (both scratch, so that a loop of solves allocates nothing).
    Raises ``LinAlgError("Singular matrix")`` as ``np.linalg.solve`` does.
    """
    n = a_t.shape[0]
    work[0], work[1], work[2], work[3], work[4] = n, b_t.shape[0], n, n, 0
    _dgesv(work[0:].ctypes, work[1:].ctypes, a_t.ctypes, work[2:].ctypes, pivots.ctypes, b_t.ctypes,
           work[3:].ctypes, work[4:].ctypes)
    if work[4] != 0:
        raise np.linalg.LinAlgError("Singular matrix")


@nb.njit(cache=True)
def solve(a: NDArray, b: NDArray) -> NDArray:
    """``np.linalg.solve(a, b)`` for one ``(n, n)`` matrix and ``(n, k)`` right-hand sides, the same bits."""
    a_t = np.ascontiguousarray(a.T)
    b_t = np.ascontiguousarray(b.T)
    solve_fortran(a_t, b_t, np.empty(5, np.int64), np.empty(a.shape[0], np.int64))
    return np.ascontiguousarray(b_t.T)


@nb.njit(cache=True)
def inv(a: NDArray) -> NDArray:
    """``np.linalg.inv(a)`` of one ``(n, n)`` matrix, the same bits (NumPy solves against the identity)."""
    return solve(a, np.eye(a.shape[0]))
