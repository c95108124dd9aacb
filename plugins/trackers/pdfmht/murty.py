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
and rows and columns with no finite entry are dropped before each assignment, which keeps the solves
small on the sparse matrices the tracker builds (gated pairs, rows cut to their best few columns).

The search itself is compiled (:mod:`.murty_search`, with the assignment solver of :mod:`.murty_lsap`);
this module checks the inputs and shapes the results.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from plugins.trackers.pdfmht.murty_search import k_best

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


def _check_k(k: int) -> int:
    k = int(k)
    if k < 0:
        raise ValueError(f"k must be non-negative, got {k}")
    return k


def _single(c: NDArray[np.float64], k: int) -> tuple[NDArray, NDArray, NDArray, int]:
    """The search on one hypothesis holding every row, with weight 0."""
    n = c.shape[0]
    return k_best(c, np.arange(n, dtype=np.int64), np.array([0, n], np.int64), np.zeros(1), k)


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
    costs, _, values, _ = _single(_as_cost_matrix(cost, forbidden), 1)  # the all-miss matching is always feasible
    return float(costs[0]), values[0]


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
    costs, _, values, _ = _single(_as_cost_matrix(cost, forbidden), _check_k(k))
    return list(zip(costs.tolist(), values, strict=True))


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
    row_sets: list[NDArray[np.int64]] = []
    weights = np.empty(len(hypotheses))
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
        weights[h] = w
    starts = np.zeros(len(row_sets) + 1, np.int64)
    starts[1:] = np.cumsum([r.size for r in row_sets])
    flat = np.concatenate(row_sets) if row_sets else np.zeros(0, np.int64)
    costs, hyps, values, _ = k_best(c, flat, starts, weights, k)
    return list(zip(costs.tolist(), hyps.tolist(), values, strict=True))
