"""The compiled steps of one Murty subproblem (:mod:`.murty`): the constrained augmented matrix, and its result.

Why compiled: on tracker-sized matrices the overhead of a dozen small NumPy calls per subproblem,
not the assignment itself, dominated the MHT's time; one numba pass builds what
``linear_sum_assignment`` needs.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray


@njit(cache=True)
def build_subproblem(
    cost: NDArray[np.float64],
    fixed: NDArray[np.bool_],
    base: NDArray[np.int64],
    bans: NDArray[np.int64],
    new_row: int,
    new_value: int,
) -> tuple[bool, NDArray[np.int64], NDArray[np.float64], NDArray[np.int64], NDArray[np.int64],
           NDArray[np.int64], NDArray[np.int64]]:
    """Constrained subproblem → the small augmented matrix handed to ``linear_sum_assignment``.

    Rows ``fixed`` keep their value in ``base``; the ``(row, value)`` pairs of ``bans`` (value −1 =
    the row's miss column), plus ``(new_row, new_value)`` when ``new_row >= 0``, are removed. Bans on
    fixed rows are dropped, being moot. Rows left with no finite real entry can only miss, and
    columns with none can only stay unpaired, so both are kept out of the augmented matrix.

    One compiled pass replaces a dozen small NumPy calls: their overhead, not the assignment, is what
    dominates on tracker-sized matrices.

    Returns
    -------
    feasible : bool
        False when some row has no option left (then the other outputs are empty).
    values : (n,) int64
        Fixed rows' values, −1 elsewhere (to be completed by :func:`finish_assignment`).
    aug : (nr, nc + nr) float64
        Live rows × (live columns, then one private miss column per live row).
    live_rows : (nr,) int64
        Row of ``cost`` for each row of ``aug``.
    col_of : (nc + nr,) int64
        Column of ``cost`` for each column of ``aug``, −1 for the miss columns.
    split_rows : int64
        Free rows with more than one option: the only ones whose Murty child can be non-empty.
    kept_bans : (b, 2) int64
        The bans on free rows, the new one included: what this subproblem's children inherit.
    """
    n, m = cost.shape
    kept_bans = _kept_bans(fixed, bans, new_row, new_value)
    values, allowed, miss_ok = _options(cost, fixed, base, kept_bans)
    row_count = np.zeros(n, dtype=np.int64)
    col_live = np.zeros(m, dtype=np.bool_)
    n_split = nr = 0
    for i in range(n):
        if fixed[i]:
            continue
        for j in range(m):
            if allowed[i, j]:
                row_count[i] += 1
                col_live[j] = True
        options = row_count[i] + miss_ok[i]
        if options == 0:
            empty = np.empty(0, dtype=np.int64)
            return False, empty, np.empty((0, 0)), empty, empty, empty, kept_bans
        n_split += options > 1
        nr += row_count[i] > 0
    nc = 0
    for j in range(m):
        nc += col_live[j]

    split_rows = np.empty(n_split, dtype=np.int64)
    live_rows = np.empty(nr, dtype=np.int64)
    n_split = nr = 0
    for i in range(n):
        if fixed[i]:
            continue
        if row_count[i] + miss_ok[i] > 1:
            split_rows[n_split] = i
            n_split += 1
        if row_count[i] > 0:
            live_rows[nr] = i
            nr += 1
    aug, col_of = _augmented(cost, allowed, miss_ok, live_rows, col_live, nc)
    return True, values, aug, live_rows, col_of, split_rows, kept_bans


@njit(cache=True)
def _kept_bans(fixed: NDArray[np.bool_], bans: NDArray[np.int64], new_row: int, new_value: int
               ) -> NDArray[np.int64]:
    """The bans on free rows, ``(new_row, new_value)`` appended when ``new_row >= 0`` (bans on fixed rows are moot)."""
    n_bans = bans.shape[0]
    kept_bans = np.empty((n_bans + 1, 2), dtype=np.int64)
    n_kept = 0
    for b in range(n_bans + 1):
        if b < n_bans:
            row, value = bans[b, 0], bans[b, 1]
        elif new_row >= 0:
            row, value = new_row, new_value
        else:
            break
        if not fixed[row]:
            kept_bans[n_kept, 0] = row
            kept_bans[n_kept, 1] = value
            n_kept += 1
    return kept_bans[:n_kept]


@njit(cache=True)
def _options(cost: NDArray[np.float64], fixed: NDArray[np.bool_], base: NDArray[np.int64],
             kept_bans: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.bool_], NDArray[np.bool_]]:
    """Fixed rows' values (−1 elsewhere); ``allowed[i, j]``: free row i may take free column j; ``miss_ok[i]``."""
    n, m = cost.shape
    values = np.empty(n, dtype=np.int64)
    col_used = np.zeros(m, dtype=np.bool_)
    for i in range(n):
        values[i] = base[i] if fixed[i] else -1
        if fixed[i] and base[i] >= 0:
            col_used[base[i]] = True
    allowed = np.zeros((n, m), dtype=np.bool_)
    miss_ok = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        if not fixed[i]:
            miss_ok[i] = True
            for j in range(m):
                allowed[i, j] = cost[i, j] < np.inf and not col_used[j]
    for b in range(kept_bans.shape[0]):
        row, value = kept_bans[b, 0], kept_bans[b, 1]
        if value < 0:
            miss_ok[row] = False
        else:
            allowed[row, value] = False
    return values, allowed, miss_ok


@njit(cache=True)
def _augmented(cost: NDArray[np.float64], allowed: NDArray[np.bool_], miss_ok: NDArray[np.bool_],
               live_rows: NDArray[np.int64], col_live: NDArray[np.bool_], nc: int
               ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Live rows × (live columns, then one private miss column per live row), and each column's column of ``cost``."""
    nr = live_rows.size
    col_of = np.empty(nc + nr, dtype=np.int64)
    c = 0
    for j in range(cost.shape[1]):
        if col_live[j]:
            col_of[c] = j
            c += 1
    for a in range(nr):
        col_of[nc + a] = -1
    aug = np.empty((nr, nc + nr))
    for a in range(nr):
        i = live_rows[a]
        for c in range(nc + nr):
            aug[a, c] = np.inf
        for c in range(nc):
            j = col_of[c]
            if allowed[i, j]:
                aug[a, c] = cost[i, j]
        if miss_ok[i]:
            aug[a, nc + a] = 0.0
    return aug, col_of


@njit(cache=True)
def finish_assignment(
    cost: NDArray[np.float64], values: NDArray[np.int64], live_rows: NDArray[np.int64],
    col_of: NDArray[np.int64], assigned: NDArray[np.int64],
) -> float:
    """Write the solver's columns into ``values`` and return the matching's cost.

    The cost is summed over the matching in row order, not taken from the solver's objective, so the
    same matching gets the same float whichever subproblem found it and ties stay exact ties.
    """
    for a in range(live_rows.size):
        values[live_rows[a]] = col_of[assigned[a]]
    total = 0.0
    for i in range(values.size):
        if values[i] >= 0:
            total += cost[i, values[i]]
    return total
