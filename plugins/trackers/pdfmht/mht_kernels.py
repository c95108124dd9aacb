"""The compiled per-hypothesis loops of :mod:`.mht`: prior weights, distinct children, pruning, merging.

Why compiled: each is a loop over hypotheses (and their objects) that ran as Python code every frame,
with a dictionary of children and a ``np.unique`` over rows; with ten hypotheses those loops cost more
than the filters they feed. Each kernel does exactly what the Python did, in the same order, so the
children, their numbering and the merged hypotheses are unchanged.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from plugins.trackers.pdfmht.murty_sum import gather_sum


@njit(cache=True)
def miss_probability(exist: NDArray, detectability: NDArray, obj_vis: NDArray, rows: NDArray
                     ) -> tuple[NDArray, NDArray]:
    """P(object ``rows[a]`` is missed) = 1 − r·d·v (floored at 1e-300, for the log), and each slot's row (−1: none)."""
    out = np.empty(rows.size)
    row_of_slot = np.full(exist.size, -1, np.int64)
    for a in range(rows.size):
        k = rows[a]
        out[a] = max(1.0 - exist[k] * detectability[k] * obj_vis[k], 1e-300)
        row_of_slot[k] = a
    return out, row_of_slot


@njit(cache=True)
def priors(members: NDArray[np.bool_], row_of_slot: NDArray[np.int64], all_missed: NDArray[np.float64],
           cost: NDArray[np.float64]) -> tuple[NDArray, NDArray, NDArray]:
    """Each prior hypothesis's rows and weight (step 1 of :mod:`.mht`): (rows, starts, weights).

    Hypothesis ``h`` holds rows ``rows[starts[h]:starts[h + 1]]`` (its member slots' rows, in slot
    order) and weighs ``cost[h]`` plus the sum of ``all_missed`` over them (summed as numpy sums).
    """
    n_hyp, n_slots = members.shape
    starts = np.zeros(n_hyp + 1, np.int64)
    for h in range(n_hyp):
        count = 0
        for s in range(n_slots):
            count += members[h, s]
        starts[h + 1] = starts[h] + count
    rows = np.empty(starts[n_hyp], np.int64)
    weights = np.empty(n_hyp)
    for h in range(n_hyp):
        p = starts[h]
        for s in range(n_slots):
            if members[h, s]:
                rows[p] = row_of_slot[s]
                p += 1
        weights[h] = cost[h] + gather_sum(all_missed, rows, starts[h], starts[h + 1] - starts[h])
    return rows, starts, weights


@njit(cache=True)
def children(hyp: NDArray[np.int64], row_to_col: NDArray[np.int64], rows: NDArray[np.int64], starts: NDArray,
             slot_of_row: NDArray[np.int64], n_slots: int, n_detections: int) -> tuple[NDArray, NDArray, NDArray]:
    """Distinct children of the posteriors (step 3): parent slot (−1 = new), detection (−1 = missed), membership.

    Posterior ``o`` extends prior ``hyp[o]`` by ``row_to_col[o]``. Children are numbered in order of first
    appearance: posterior by posterior, its objects in row order, then its unassigned detections.
    """
    n_out = hyp.size
    index = np.full((n_slots + 1, n_detections + 1), -1, np.int64)  # [slot + 1, detection + 1]; slot −1 = new
    parent = np.empty(n_out * (starts[-1] + n_detections) + 1, np.int64)
    det = np.empty_like(parent)
    member_of = np.empty_like(parent)
    owner = np.empty_like(parent)
    n_keys = n_links = 0
    assigned = np.empty(n_detections, np.bool_)
    for o in range(n_out):
        h = hyp[o]
        assigned[:] = False
        for p in range(starts[h], starts[h + 1]):
            j = row_to_col[o, rows[p]]
            if j >= 0:
                assigned[j] = True
            n_keys = _key(index, parent, det, slot_of_row[rows[p]], j, n_keys)
            member_of[n_links], owner[n_links] = index[slot_of_row[rows[p]] + 1, j + 1], o
            n_links += 1
        for j in range(n_detections):
            if not assigned[j]:
                n_keys = _key(index, parent, det, -1, j, n_keys)
                member_of[n_links], owner[n_links] = index[0, j + 1], o
                n_links += 1
    membership = np.zeros((n_out, n_keys), np.bool_)
    for link in range(n_links):
        membership[owner[link], member_of[link]] = True
    return parent[:n_keys].copy(), det[:n_keys].copy(), membership


@njit(cache=True)
def _key(index: NDArray, parent: NDArray, det: NDArray, slot: int, j: int, n_keys: int) -> int:
    """Number child (slot, j) if new; the new count."""
    if index[slot + 1, j + 1] < 0:
        index[slot + 1, j + 1] = n_keys
        parent[n_keys], det[n_keys] = slot, j
        n_keys += 1
    return n_keys


@njit(cache=True)
def first_distinct(members: NDArray[np.bool_], order: NDArray[np.int64]) -> NDArray[np.int64]:
    """The hypotheses, ascending, that come first in ``order`` among those with their membership row."""
    n = order.size
    keep = np.zeros(members.shape[0], np.bool_)
    for a in range(n):
        x = order[a]
        duplicate = False
        for b in range(a):
            y = order[b]
            if keep[y]:
                same = True
                for c in range(members.shape[1]):
                    if members[x, c] != members[y, c]:
                        same = False
                        break
                if same:
                    duplicate = True
                    break
        keep[x] = not duplicate
    return np.flatnonzero(keep)


@njit(cache=True)
def prune_keep(weight: NDArray[np.float64], support: NDArray[np.float64], exist: NDArray[np.float64], k: int
               ) -> NDArray[np.int64]:
    """The children kept (step 4), ascending: the ``k`` of highest weight × support (alive only), ties by index, > 0."""
    n = weight.size
    score = np.empty(n)
    for c in range(n):
        score[c] = -(weight[c] * support[c] * (1.0 if exist[c] > 0 else 0.0))
    top = np.sort(np.argsort(score, kind="mergesort")[:k])
    n_kept = 0
    for c in top:
        n_kept += -score[c] > 0
    kept = np.empty(n_kept, np.int64)
    n_kept = 0
    for c in top:
        if -score[c] > 0:
            kept[n_kept] = c
            n_kept += 1
    return kept


@njit(cache=True)
def merge(membership: NDArray[np.bool_], keep: NDArray[np.int64], costs: NDArray[np.float64], k: int
          ) -> tuple[NDArray, NDArray]:
    """Posterior hypotheses over the kept children in slots ``0..len(keep)``, identical ones merged (the cheapest
    stays): (costs relative to the best, memberships ``(H', k)``)."""
    n_hyp = costs.size
    members = np.zeros((n_hyp, k), np.bool_)
    for h in range(n_hyp):
        for s in range(keep.size):
            members[h, s] = membership[h, keep[s]]
    chosen = first_distinct(members, np.argsort(costs, kind="mergesort"))
    best = np.inf
    for h in chosen:
        best = min(best, costs[h])
    out = np.empty(chosen.size)
    for a in range(chosen.size):
        out[a] = costs[chosen[a]] - best
    return out, members[chosen]


@njit(cache=True)
def split_children(parent: NDArray[np.int64], det: NDArray[np.int64]) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """(slot each child is copied from, matched, missed, new children), ascending; a new child copies slot 0."""
    n = parent.size
    source = np.empty(n, np.int64)
    counts = np.zeros(3, np.int64)
    kind = np.empty(n, np.int64)  # 0 matched, 1 missed, 2 new
    for c in range(n):
        source[c] = max(parent[c], 0)
        kind[c] = 2 if parent[c] < 0 else (0 if det[c] >= 0 else 1)
        counts[kind[c]] += 1
    matched, missed, new = np.empty(counts[0], np.int64), np.empty(counts[1], np.int64), np.empty(counts[2], np.int64)
    counts[:] = 0
    for c in range(n):
        if kind[c] == 0:
            matched[counts[0]] = c
        elif kind[c] == 1:
            missed[counts[1]] = c
        else:
            new[counts[2]] = c
        counts[kind[c]] += 1
    return source, matched, missed, new
