"""SciPy's assignment solver, imported the first time it is needed.

Why: ``scipy.optimize`` takes ~0.4 s to import, and the modules that solve assignments (the metrics, the
trackers' association) are imported by :mod:`framework.api` or by plugin discovery, hence by
``python run.py --help``; only running or scoring solves one. The function is SciPy's own (same results,
same tie-breaking), looked up once.
"""

from __future__ import annotations

from typing import Any

from numpy.typing import NDArray

_solve: Any = None


def linear_sum_assignment(cost: NDArray, maximize: bool = False) -> tuple[NDArray, NDArray]:
    """:func:`scipy.optimize.linear_sum_assignment` (imported on the first call)."""
    global _solve
    if _solve is None:
        from scipy.optimize import linear_sum_assignment as scipy_solver

        _solve = scipy_solver
    return _solve(cost, maximize=maximize)
