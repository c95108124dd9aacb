"""The compiled Murty search (``murty_search``, ``murty_lsap``, ``murty_sum``) against the Python search it replaced.

Why exact equality, not just "a k-best list": the MHT's outputs must stay bit-identical, and with tied
costs several k-best lists are correct; which one comes out depends on the solver's choice among tied
optimal matchings and on the heap's pop order. So the reference below is the former implementation
(a Python loop of ``heapq`` and ``scipy.optimize.linear_sum_assignment`` calls, kept here, slow), and
the compiled one must return the same costs (to the bit), hypotheses and matchings on random matrices
full of ties (small integer costs, zeros, repeated hypotheses, equal weights).
"""

from __future__ import annotations

import heapq

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from plugins.trackers.pdfmht.murty import mht_k_best
from plugins.trackers.pdfmht.murty_lsap import assign
from plugins.trackers.pdfmht.murty_sum import gather_sum


def _reference_solve(cost: NDArray, fixed: NDArray, base: NDArray, bans: list[tuple[int, int]]):
    """The former subproblem: (cost, values, split rows) of the best matching under the constraints, or None."""
    n, m = cost.shape
    values = np.where(fixed, base, -1)
    used = np.zeros(m, bool)
    used[base[fixed & (base >= 0)]] = True
    allowed = np.isfinite(cost) & ~used[None, :] & ~fixed[:, None]
    miss_ok = ~fixed.copy()
    for row, value in bans:
        if not fixed[row]:
            if value < 0:
                miss_ok[row] = False
            else:
                allowed[row, value] = False
    options = allowed.sum(axis=1) + miss_ok
    if np.any(options[~fixed] == 0):
        return None
    split = np.flatnonzero(~fixed & (options > 1))
    live = np.flatnonzero(~fixed & allowed.any(axis=1))
    cols = np.flatnonzero(allowed[live].any(axis=0)) if live.size else np.zeros(0, np.int64)
    if live.size:
        aug = np.full((live.size, cols.size + live.size), np.inf)
        aug[:, : cols.size] = np.where(allowed[np.ix_(live, cols)], cost[np.ix_(live, cols)], np.inf)
        aug[np.arange(live.size), cols.size + np.arange(live.size)] = np.where(miss_ok[live], 0.0, np.inf)
        try:
            _, assigned = linear_sum_assignment(aug)
        except ValueError:
            return None
        col_of = np.concatenate([cols, np.full(live.size, -1)])
        values[live] = col_of[assigned]
    total = 0.0
    for i in range(n):
        if values[i] >= 0:
            total += cost[i, values[i]]
    return total, values, split


def reference_mht_k_best(cost: NDArray, hypotheses: list[tuple[float, NDArray]], k: int) -> list:
    """The former lazy search: one heap of (key, kind, seq, payload) over every hypothesis's Murty tree."""
    floor = np.minimum(cost.min(axis=1), 0.0) if cost.shape[1] else np.zeros(cost.shape[0])
    blocks = [cost[rows] for _, rows in hypotheses]
    heap = [(w + float(floor[rows].sum()), 1, h, h) for h, (w, rows) in enumerate(hypotheses)]
    heap = [entry for entry in heap if np.isfinite(entry[0])]
    heapq.heapify(heap)
    seq, out = len(hypotheses), []
    while heap and len(out) < k:
        key, kind, _, payload = heapq.heappop(heap)
        if kind == 0:
            h, fixed, values, split, bans = payload
            out.append((key, h, values))
            for child in range(split.size):
                heapq.heappush(heap, (key, 2, seq, (payload, child)))
                seq += 1
            continue
        if kind == 1:
            h, n = payload, blocks[payload].shape[0]
            fixed, base, bans = np.zeros(n, bool), np.full(n, -1), []
        else:
            (h, parent_fixed, base, split, parent_bans), child = payload
            fixed = parent_fixed.copy()
            fixed[split[:child]] = True
            bans = [*parent_bans, (int(split[child]), int(base[split[child]]))]
        solved = _reference_solve(blocks[h], fixed, base, bans)
        if solved is not None:
            total, values, new_split = solved
            heapq.heappush(heap, (hypotheses[h][0] + total, 0, seq, (h, fixed, values, new_split, bans)))
            seq += 1
    out.sort(key=lambda t: (t[0], t[1], tuple(t[2].tolist())))
    result = []
    for total, h, values in out:
        full = np.full(cost.shape[0], -1)
        full[hypotheses[h][1]] = values
        result.append((total, h, full.tolist()))
    return result


def _random_case(rng: np.random.Generator) -> tuple[NDArray, list[tuple[float, NDArray]], int]:
    n, m = int(rng.integers(0, 8)), int(rng.integers(0, 7))
    style = rng.integers(0, 3)
    if style == 0:  # exact ties everywhere
        cost = rng.integers(-3, 2, (n, m)).astype(float)
    elif style == 1:
        cost = rng.uniform(-6.0, 3.0, (n, m))
    else:  # zero-cost pairs tie with leaving both unpaired
        cost = np.where(rng.random((n, m)) < 0.5, 0.0, -1.0)
    cost[rng.random((n, m)) < rng.uniform(0.0, 0.7)] = np.inf
    hypotheses = []
    for _ in range(int(rng.integers(1, 5))):
        rows = np.flatnonzero(rng.random(n) < 0.7)
        weight = float(rng.integers(0, 3)) if style == 0 else float(rng.uniform(0.0, 4.0))
        hypotheses.append((np.inf if rng.random() < 0.1 else weight, rows))
    if rng.random() < 0.3 and hypotheses:
        hypotheses.append(hypotheses[0])  # a repeated hypothesis: every one of its solutions ties
    return cost, hypotheses, int(rng.integers(0, 25))


@pytest.mark.parametrize("seed", range(8))
def test_compiled_search_equals_former_python_search(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(150):
        cost, hypotheses, k = _random_case(rng)
        expected = reference_mht_k_best(cost, hypotheses, k)
        got = [(c, h, v.tolist()) for c, h, v in mht_k_best(cost, hypotheses, k)]
        assert got == expected


def test_assign_equals_scipy_with_ties_and_forbidden_entries() -> None:
    rng = np.random.default_rng(5)
    for t in range(3000):
        nr = int(rng.integers(1, 7))
        nc = nr + int(rng.integers(0, 6))
        cost = [rng.integers(-3, 3, (nr, nc)).astype(float), rng.uniform(-5, 5, (nr, nc)), np.zeros((nr, nc))][t % 3]
        cost[rng.random((nr, nc)) < rng.uniform(0.0, 0.6)] = np.inf
        col4row = np.empty(nr, np.int64)
        feasible = assign(cost, col4row)
        try:
            expected = linear_sum_assignment(cost)[1]
        except ValueError:
            expected = None
        assert feasible == (expected is not None)
        if feasible:
            assert col4row.tolist() == expected.tolist()


def test_gather_sum_rounds_as_numpy_sum() -> None:
    rng = np.random.default_rng(6)
    for n in range(300):
        a = rng.standard_normal(n + 5) * 10.0 ** rng.integers(-3, 4, n + 5)
        index = rng.permutation(n + 5)[:n].astype(np.int64)
        assert gather_sum(a, index, 0, n) == a[index].sum()
        assert gather_sum(a, index, 2, max(n - 2, 0)) == a[index[2:]].sum()
