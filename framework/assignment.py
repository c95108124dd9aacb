"""SciPy's assignment solver, imported the first time it is needed.

Why: ``scipy.optimize`` takes ~0.4 s to import, and the modules that solve assignments (the metrics, the
trackers' association) are imported by :mod:`framework.api` or by plugin discovery, hence by
``python run.py --help``; only running or scoring solves one. The function is SciPy's own (same results,
same tie-breaking), looked up once.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

_solve: Any = None


def linear_sum_assignment(cost: NDArray, maximize: bool = False) -> tuple[NDArray, NDArray]:
    """:func:`scipy.optimize.linear_sum_assignment` (imported on the first call)."""
    global _solve
    if _solve is None:
        from scipy.optimize import linear_sum_assignment as scipy_solver

        _solve = scipy_solver
    return _solve(cost, maximize=maximize)


def forced_pairs(allowed: NDArray) -> tuple[NDArray, NDArray] | None:
    """The (row, column) pairs of ``allowed`` when they already form a matching, else None.

    When every row and every column of a boolean matrix has at most one ``True``, and the ``True`` entries
    are exactly those with a positive gain, every maximum-gain assignment contains all of them: the solver
    is not needed. The pairs come in row order, as :func:`linear_sum_assignment` returns them. The caller
    states why its gains make this exact (see its docstring).
    """
    if allowed.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    if allowed.sum(axis=0).max() > 1 or allowed.sum(axis=1).max() > 1:
        return None
    return np.nonzero(allowed)
