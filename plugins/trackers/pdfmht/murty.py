"""Best and k-best partial assignments for PDFMHT data association (SPEC §1.7, §1.9).

The tracker's cost matrix ``C`` (objects × measurements) is *relative*: ``C[i, j]`` is the cost of
pairing object ``i`` with measurement ``j`` minus the cost of leaving both unpaired (object missed,
measurement new or false). Leaving a row or a column unpaired therefore costs 0, and a joint
association is a partial one-to-one matching whose cost is the sum of ``C`` over its pairs. Entries
at or above ``forbidden`` (``np.inf`` by default) can never be paired.

Encoding. Each row ``i`` gets a private "miss" column, so the problem becomes a rectangular
assignment of every row to either a real column or its own miss column (``n × (m + n)``). Every
partial matching has exactly one representation in this form, which is what Murty's partitioning
needs: the classic square form with dummy rows and a zero dummy-to-dummy block represents a
matching with ``r`` pairs ``r!`` times and would yield duplicates. Columns need no dummies because
a rectangular assignment may leave columns unused.

Murty's method (1968) partitions the solutions of a subproblem, minus its best solution ``s``, into
children: for the partitioned rows ``i_1, i_2, …`` child ``l`` fixes rows ``i_1 … i_{l-1}`` to their
values in ``s`` and bans ``s(i_l)`` for row ``i_l`` (banning the miss column forces the row to be
paired). Children are pushed on a heap keyed by their parent's cost, a valid lower bound, and only
solved when popped, so the search stops as soon as ``k`` solutions are out. In the
hypothesis-oriented MHT (Motro & Ghosh, FUSION 2019) the roots of all prior hypotheses share the
heap, keyed by prior weight plus a cheap lower bound, so a poor hypothesis is never solved at all.

Rows that have a single option left in a subproblem are never partitioned (their child is empty),
and rows and columns with no finite entry are dropped before each ``linear_sum_assignment`` call,
which keeps the solves small on the sparse matrices the tracker builds (gated pairs, rows cut to
their best few columns).
"""

from __future__ import annotations

import heapq
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linear_sum_assignment

from plugins.trackers.pdfmht.murty_subproblem import build_subproblem, finish_assignment

__all__ = ["best_assignment", "mht_k_best", "murty_k_best"]


def _as_cost_matrix(cost: ArrayLike, forbidden: float) -> NDArray[np.float64]:
    """Validate ``cost`` and return a float64 copy with every forbidden entry set to ``+inf``.

    NaN and ``-inf`` are rejected rather than silently forbidden, since they point to a bug in the
    cost computation upstream.
    """
    c = np.array(cost, dtype=np.float64)
    if c.ndim != 2:
        raise ValueError(f"cost matrix must be 2-D, got shape {c.shape}")
    if np.isnan(c).any():
        raise ValueError("cost matrix contains NaN")
    if np.isneginf(c).any():
        raise ValueError("cost matrix contains -inf")
    c[c >= forbidden] = np.inf
    return c


def _row_floor(cost: NDArray[np.float64]) -> NDArray[np.float64]:
    """Each row's most negative entry (0 if none is negative): the cheapest a row can contribute."""
    if cost.shape[1] == 0:
        return np.zeros(cost.shape[0])
    return np.minimum(cost.min(axis=1), 0.0)


def _check_k(k: int) -> int:
    k = int(k)
    if k < 0:
        raise ValueError(f"k must be non-negative, got {k}")
    return k


_NO_BANS = np.empty((0, 2), dtype=np.int64)


class _Subproblem:
    """One hypothesis's cost block and the bookkeeping to solve its Murty subproblems.

    The block (the hypothesis's rows of the full matrix) is only cut out when the hypothesis is
    first solved, since most prior hypotheses of an MHT step are never reached.
    """

    def __init__(
        self, full: NDArray[np.float64], rows: NDArray[np.int64] | None = None, weight: float = 0.0,
        row_floor: NDArray[np.float64] | None = None,
    ) -> None:
        self.full, self.rows, self.weight = full, rows, weight
        if row_floor is None:
            row_floor = _row_floor(full)
        # no matching can cost less than the weight plus each row's most negative entry
        self.bound = weight + float(row_floor.sum() if rows is None else row_floor[rows].sum())

    @cached_property
    def cost(self) -> NDArray[np.float64]:
        """(r, m) block, +inf where forbidden."""
        return self.full if self.rows is None else np.ascontiguousarray(self.full[self.rows])

    def solve(
        self, fixed: NDArray[np.bool_] | None, base: NDArray[np.int64] | None, bans: NDArray[np.int64],
        new_ban: tuple[int, int] = (-1, -1),
    ) -> _Node | None:
        """Best matching with rows ``fixed`` taken from ``base`` and ``bans`` + ``new_ban`` removed.

        ``fixed`` None means no row is fixed (a root). Returns the solved node (cost excluding the
        weight), or ``None`` when the subproblem has no feasible matching.
        """
        cost = self.cost
        if fixed is None or base is None:
            fixed = np.zeros(cost.shape[0], dtype=bool)
            base = np.full(cost.shape[0], -1, dtype=np.int64)
        feasible, values, aug, live_rows, col_of, split_rows, kept = build_subproblem(cost, fixed, base, bans, *new_ban)
        if not feasible:
            return None
        if live_rows.size:
            try:
                _rows, assigned = linear_sum_assignment(aug)  # _rows is 0..nr-1: every row is assigned
            except ValueError:  # no assignment avoids every +inf entry
                return None
        else:
            assigned = np.empty(0, dtype=np.int64)
        total = finish_assignment(cost, values, live_rows, col_of, assigned.astype(np.int64, copy=False))
        return _Node(total, fixed, kept, values, split_rows)


@dataclass
class _Node:
    """A solved Murty subproblem: its constraints, its best matching and the rows to partition."""

    cost: float  # of the matching, prior weight excluded
    fixed: NDArray[np.bool_]
    bans: NDArray[np.int64]  # (b, 2) (row, value) pairs on free rows, value −1 = miss
    values: NDArray[np.int64]
    split_rows: NDArray[np.int64]
    hyp: int = 0


# Heap entries are (key, kind, seq, payload) tuples; seq is unique, so payloads are never compared.
# kind 0 = solved node (payload _Node); kind 1 = unsolved hypothesis root (payload hypothesis index);
# kind 2 = unsolved Murty child (payload (parent _Node, child number)). Unsolved keys are lower
# bounds, and a solved node pops before unsolved entries with the same key.
_SOLVED, _ROOT, _CHILD = 0, 1, 2


def _k_best(problems: list[_Subproblem], k: int) -> list[tuple[float, int, NDArray[np.int64]]]:
    """Lazy global Murty search over the subproblem trees of several hypotheses.

    Returns up to ``k`` ``(cost, hypothesis, row → column)`` triples in ascending cost, ties
    ordered by hypothesis index, then lexicographically by the matching.
    """
    heap: list[tuple[float, int, int, object]] = [
        (prob.bound, _ROOT, h, h) for h, prob in enumerate(problems) if np.isfinite(prob.bound)
    ]
    heapq.heapify(heap)
    seq = len(problems)

    out: list[tuple[float, int, NDArray[np.int64]]] = []
    while heap and len(out) < k:
        key, kind, _, payload = heapq.heappop(heap)
        if kind == _SOLVED:  # emit it, push its (unsolved) partition
            node: _Node = payload  # type: ignore[assignment]
            out.append((key, node.hyp, node.values))
            for child in range(node.split_rows.size):
                heapq.heappush(heap, (key, _CHILD, seq, (node, child)))
                seq += 1
            continue

        if kind == _ROOT:
            hyp: int = payload  # type: ignore[assignment]
            solved = problems[hyp].solve(None, None, _NO_BANS)
        else:
            parent, child = payload  # type: ignore[misc]
            hyp = parent.hyp
            row = int(parent.split_rows[child])
            fixed = parent.fixed.copy()
            fixed[parent.split_rows[:child]] = True
            solved = problems[hyp].solve(fixed, parent.values, parent.bans, (row, int(parent.values[row])))
        if solved is None:
            continue
        solved.hyp = hyp
        heapq.heappush(heap, (problems[hyp].weight + solved.cost, _SOLVED, seq, solved))
        seq += 1

    out.sort(key=lambda t: (t[0], t[1], tuple(t[2].tolist())))
    return out


def best_assignment(cost: ArrayLike, forbidden: float = np.inf) -> tuple[float, NDArray[np.int64]]:
    """Lowest-cost partial matching (the single-hypothesis association of SPEC §1.7).

    Parameters
    ----------
    cost : array_like, shape (n, m)
        Pair costs relative to leaving both ends unpaired (an unpaired row or column costs 0).
    forbidden : float
        Entries ``>= forbidden`` are never paired.

    Returns
    -------
    cost : float
        Sum of ``cost`` over the pairs (≤ 0, since the empty matching costs 0).
    row_to_col : ndarray of int64, shape (n,)
        Column paired with each row, −1 if unpaired.

    Notes
    -----
    Uses the same solver as the root of :func:`murty_k_best`, so both return the same matching
    even when several optimal matchings tie (for instance when zero-cost pairs exist).
    """
    c = _as_cost_matrix(cost, forbidden)
    prob = _Subproblem(c)
    solved = prob.solve(None, None, _NO_BANS)
    assert solved is not None  # the all-miss matching is always feasible at the root
    return solved.cost, solved.values


def murty_k_best(cost: ArrayLike, k: int, forbidden: float = np.inf) -> list[tuple[float, NDArray[np.int64]]]:
    """The ``k`` lowest-cost distinct partial matchings, by Murty's partitioning.

    Parameters
    ----------
    cost : array_like, shape (n, m)
        Pair costs relative to leaving both ends unpaired. Positive entries are allowed: they never
        appear in the best matching but do appear further down the list.
    k : int
        Number of matchings wanted; fewer are returned if fewer exist.
    forbidden : float
        Entries ``>= forbidden`` are never paired.

    Returns
    -------
    list of (cost, row_to_col)
        Ascending in cost; equal costs ordered lexicographically by ``row_to_col`` (−1 = unpaired).
        When several matchings tie at the ``k``-th cost, which of them are kept depends on the
        partition order, deterministically.
    """
    c = _as_cost_matrix(cost, forbidden)
    k = _check_k(k)
    return [(total, values) for total, _, values in _k_best([_Subproblem(c)], k)]


def mht_k_best(
    cost_full: ArrayLike,
    hypotheses: Sequence[tuple[float, ArrayLike]],
    k: int,
    forbidden: float = np.inf,
) -> list[tuple[float, int, NDArray[np.int64]]]:
    """Hypothesis-oriented MHT step: the ``k`` best (prior hypothesis, joint association) pairs.

    Parameters
    ----------
    cost_full : array_like, shape (n, m)
        Pair costs for every candidate object (row) against every measurement, relative to leaving
        both unpaired.
    hypotheses : sequence of (weight, rows)
        Prior hypotheses: ``weight`` is its cost (negative log weight, lower is better; ``+inf``
        drops the hypothesis) and ``rows`` the rows of ``cost_full`` it contains, as indices (no
        repeats) or as a boolean membership mask of length ``n`` (the form fastmurty's ``mhtda``
        takes).
    k : int
        Number of posterior hypotheses wanted; fewer are returned if fewer exist.
    forbidden : float
        Entries ``>= forbidden`` are never paired.

    Returns
    -------
    list of (cost, hypothesis, row_to_col)
        ``cost`` is the prior weight plus the association cost; ``row_to_col`` (shape (n,)) gives the
        column of each row of ``cost_full``, −1 for rows unpaired or not in the hypothesis. Ascending
        in cost, ties ordered by hypothesis index then lexicographically by ``row_to_col``.

    Notes
    -----
    All hypotheses share one heap, and a hypothesis is only solved once its lower bound (weight plus
    each row's most negative entry) reaches the top, so poor prior hypotheses cost nothing.
    """
    c = _as_cost_matrix(cost_full, forbidden)
    k = _check_k(k)
    n_rows = c.shape[0]
    floor = _row_floor(c)
    row_sets: list[NDArray[np.int64]] = []
    problems: list[_Subproblem] = []
    for h, (weight, rows) in enumerate(hypotheses):
        w = float(weight)
        if np.isnan(w) or w == -np.inf:
            raise ValueError(f"hypothesis {h} has weight {w}")
        r = np.asarray(rows)
        if r.dtype == np.bool_:
            if r.shape != (n_rows,):
                raise ValueError(f"hypothesis {h}: a membership mask must have shape ({n_rows},), got {r.shape}")
            r = np.flatnonzero(r)
        r = r.astype(np.int64).reshape(-1)
        if r.size and (r.min() < 0 or r.max() >= n_rows):
            raise ValueError(f"hypothesis {h} has rows outside 0..{n_rows - 1}")
        if np.unique(r).size != r.size:
            raise ValueError(f"hypothesis {h} repeats a row")
        row_sets.append(r)
        problems.append(_Subproblem(c, r, w, floor))

    out = []
    for total, h, values in _k_best(problems, k):
        full = np.full(n_rows, -1, dtype=np.int64)
        full[row_sets[h]] = values
        out.append((total, h, full))
    return out
