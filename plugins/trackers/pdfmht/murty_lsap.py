"""Rectangular linear assignment (shortest augmenting paths) as a numba function, for the Murty search.

Why our own solver: the k-best search (:mod:`.murty_search`) runs a few dozen small assignments per
frame, and calling ``scipy.optimize.linear_sum_assignment`` from Python for each one cost more in call
overhead than the assignments themselves. Compiled, the whole search runs in one call.

Why this algorithm, step for step: the MHT's hypotheses must stay exactly what they were with scipy's
solver, including which optimal matching is returned when several tie (ties decide Murty's partition,
hence which solutions fill the last of the ``k`` places). So this is the shortest augmenting path method
(Jonker–Volgenant style, as described by Crouse, IEEE TAES 2016) with the choices scipy makes: rows are
augmented in order, the columns still to scan are kept in a list that starts in *descending* order and
loses the scanned column by swapping in the last one, a column of equal path cost is preferred when it
is unassigned, and the dual updates are the same float operations in the same order. The tests compare
it with scipy on random matrices full of ties.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray


@njit(cache=True)
def _augmenting_path(cost: NDArray, nc: int, u: NDArray, v: NDArray, path: NDArray, row4col: NDArray,
                     spc: NDArray, start: int, seen_row: NDArray, seen_col: NDArray, remaining: NDArray
                     ) -> tuple[int, float]:
    """Dijkstra from row ``start`` over reduced costs to the nearest free column: (sink, path cost); sink −1 if none."""
    min_val = 0.0
    n_left = nc
    for it in range(nc):
        remaining[it] = nc - it - 1
    seen_row[:] = False
    seen_col[:] = False
    spc[:] = np.inf
    i = start
    sink = -1
    while sink == -1:
        index = -1
        lowest = np.inf
        seen_row[i] = True
        for it in range(n_left):
            j = remaining[it]
            r = min_val + cost[i, j] - u[i] - v[j]
            if r < spc[j]:
                path[j] = i
                spc[j] = r
            if spc[j] < lowest or (spc[j] == lowest and row4col[j] == -1):
                lowest = spc[j]
                index = it
        min_val = lowest
        if min_val == np.inf:
            return -1, min_val
        j = remaining[index]
        if row4col[j] == -1:
            sink = j
        else:
            i = row4col[j]
        seen_col[j] = True
        n_left -= 1
        remaining[index] = remaining[n_left]
    return sink, min_val


@njit(cache=True)
def assign(cost: NDArray[np.float64], col4row: NDArray[np.int64]) -> bool:
    """Minimum-cost assignment of every row of ``cost (nr, nc)``, ``nr <= nc``, into ``col4row``; False if infeasible.

    ``+inf`` entries are forbidden; infeasible means no assignment avoids them all.
    """
    nr, nc = cost.shape
    u = np.zeros(nr)
    v = np.zeros(nc)
    spc = np.empty(nc)
    path = np.full(nc, -1, np.int64)
    row4col = np.full(nc, -1, np.int64)
    col4row[:nr] = -1
    seen_row = np.zeros(nr, np.bool_)
    seen_col = np.zeros(nc, np.bool_)
    remaining = np.empty(nc, np.int64)
    for cur in range(nr):
        sink, min_val = _augmenting_path(cost, nc, u, v, path, row4col, spc, cur, seen_row, seen_col, remaining)
        if sink < 0:
            return False
        u[cur] += min_val
        for i in range(nr):
            if seen_row[i] and i != cur:
                u[i] += min_val - spc[col4row[i]]
        for j in range(nc):
            if seen_col[j]:
                v[j] -= min_val - spc[j]
        j = sink
        while True:
            i = path[j]
            row4col[j] = i
            j, col4row[i] = col4row[i], j
            if i == cur:
                break
    return True
