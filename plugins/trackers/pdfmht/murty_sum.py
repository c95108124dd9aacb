"""numpy's float64 sum, reproduced in numba, so compiled code sums exactly as the numpy code it replaced.

Why: ``np.sum`` adds pairwise (blocks of eight partial sums), not left to right, so a plain loop differs in
the last bit. The MHT's hypothesis weights and lower bounds were numpy sums; the compiled search
(:mod:`.murty_search`) must give the same floats, or a near-tie could order hypotheses differently. The
tests check this function against ``np.sum`` on random arrays of every length up to a few hundred.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray


@njit(cache=True)
def _pairwise(a: NDArray, index: NDArray, lo: int, n: int) -> float:
    """numpy's pairwise sum of ``a[index[lo:lo + n]]``."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[index[lo + i]]
        return res
    if n <= 128:
        r = np.empty(8)
        for j in range(8):
            r[j] = a[index[lo + j]]
        i = 8
        while i < n - (n % 8):
            for j in range(8):
                r[j] += a[index[lo + i + j]]
            i += 8
        res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
        while i < n:
            res += a[index[lo + i]]
            i += 1
        return res
    half = n // 2
    half -= half % 8
    return _pairwise(a, index, lo, half) + _pairwise(a, index, lo + half, n - half)


@njit(cache=True)
def gather_sum(a: NDArray[np.float64], index: NDArray[np.int64], lo: int, n: int) -> float:
    """``a[index[lo:lo + n]].sum()`` with numpy's rounding."""
    return _pairwise(a, index, lo, n)
