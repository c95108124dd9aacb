"""The compiled lazy Murty search of :mod:`.murty`: every hypothesis's subproblem tree on one heap, in one call.

Why compiled as a whole: the search solves a few dozen small subproblems per MHT frame, and with a
Python loop around them (node objects, ``heapq``, a solver call each) the overhead was most of the
tracker's time. Here nodes live in preallocated arrays, the heap is an array heap, and each subproblem
is built and solved (:func:`.murty_lsap.assign`) without leaving compiled code.

The search is exactly the one :mod:`.murty`'s docstring describes, with the same order of events: heap
entries are ``(key, kind, seq)`` (kind 0 = solved node, 1 = unsolved root, 2 = unsolved Murty child; seq
is unique, in push order, roots first by hypothesis index), so the pop sequence — and hence which
solutions fill the ``k`` places when costs tie — is fixed. A node keeps its parent and the one ban its
partition step added; its full ban list is the chain of those bans up to its root (bans on rows fixed
since are moot and skipped when the subproblem is built).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from plugins.trackers.pdfmht.murty_lsap import assign
from plugins.trackers.pdfmht.murty_sum import gather_sum

_SOLVED, _ROOT, _CHILD = 0, 1, 2


@njit(cache=True)
def _solve(cost: NDArray, rows: NDArray, r0: int, n: int, fixed: NDArray, base: NDArray, ban_row: NDArray,
           ban_val: NDArray, n_bans: int, values: NDArray, split: NDArray, allowed: NDArray, miss_ok: NDArray,
           col_used: NDArray, live: NDArray) -> tuple[bool, float, int]:
    """Best matching of block rows ``rows[r0:r0 + n]`` with ``fixed`` rows kept from ``base`` and the bans removed.

    Writes the matching into ``values`` and the free rows with more than one option (the rows to
    partition) into ``split``; returns (feasible, cost summed in row order, number of split rows).
    Rows or columns with no allowed real entry are kept out of the assignment (they can only miss).
    """
    m = cost.shape[1]
    col_used[:] = False
    for a in range(n):
        values[a] = base[a] if fixed[a] else -1
        if fixed[a] and base[a] >= 0:
            col_used[base[a]] = True
    for a in range(n):
        miss_ok[a] = not fixed[a]
        i = rows[r0 + a]
        for j in range(m):
            allowed[a, j] = not fixed[a] and cost[i, j] < np.inf and not col_used[j]
    for b in range(n_bans):
        a = ban_row[b]
        if not fixed[a]:
            if ban_val[b] < 0:
                miss_ok[a] = False
            else:
                allowed[a, ban_val[b]] = False
    col_used[:] = False  # from here: the column is live (some free row may take it)
    n_split = nr = 0
    for a in range(n):
        if fixed[a]:
            continue
        count = 0
        for j in range(m):
            if allowed[a, j]:
                count += 1
                col_used[j] = True
        options = count + miss_ok[a]
        if options == 0:
            return False, 0.0, 0
        if options > 1:
            split[n_split] = a
            n_split += 1
        if count > 0:
            live[nr] = a
            nr += 1
    if nr > 0 and not _assign_live(cost, rows, r0, allowed, miss_ok, col_used, live[:nr], values):
        return False, 0.0, 0
    total = 0.0
    for a in range(n):
        if values[a] >= 0:
            total += cost[rows[r0 + a], values[a]]
    return True, total, n_split


@njit(cache=True)
def _assign_live(cost: NDArray, rows: NDArray, r0: int, allowed: NDArray, miss_ok: NDArray, col_live: NDArray,
                 live: NDArray, values: NDArray) -> bool:
    """Assign the live rows over (live columns, then one private miss column per live row) into ``values``."""
    m, nr = cost.shape[1], live.size
    nc = 0
    for j in range(m):
        nc += col_live[j]
    col_of = np.empty(nc + nr, np.int64)
    c = 0
    for j in range(m):
        if col_live[j]:
            col_of[c] = j
            c += 1
    col_of[nc:] = -1
    aug = np.full((nr, nc + nr), np.inf)
    for a in range(nr):
        i = live[a]
        for c in range(nc):
            if allowed[i, col_of[c]]:
                aug[a, c] = cost[rows[r0 + i], col_of[c]]
        if miss_ok[i]:
            aug[a, nc + a] = 0.0
    col4row = np.empty(nr, np.int64)
    if not assign(aug, col4row):
        return False
    for a in range(nr):
        values[live[a]] = col_of[col4row[a]]
    return True


@njit(cache=True)
def _before(hk: NDArray, heap: NDArray, x: int, y: int) -> bool:
    """Heap entry ``x`` pops before ``y``: (key, kind, seq) compared as a tuple."""
    if hk[x] != hk[y]:
        return hk[x] < hk[y]
    if heap[x, 0] != heap[y, 0]:
        return heap[x, 0] < heap[y, 0]
    return heap[x, 1] < heap[y, 1]


@njit(cache=True)
def _swap(heap: NDArray, a: int, b: int) -> None:
    for col in range(heap.shape[1]):
        heap[a, col], heap[b, col] = heap[b, col], heap[a, col]


@njit(cache=True)
def _push(heap: NDArray, hk: NDArray, size: int, key: float, kind: int, seq: int, pa: int, pb: int) -> int:
    """Push ``(key, kind, seq)`` with payload ``(pa, pb)``; heap rows are (kind, seq, pa, pb); the new size."""
    pos = size
    hk[pos] = key
    heap[pos, 0], heap[pos, 1], heap[pos, 2], heap[pos, 3] = kind, seq, pa, pb
    while pos > 0:
        up = (pos - 1) // 2
        if not _before(hk, heap, pos, up):
            break
        hk[pos], hk[up] = hk[up], hk[pos]
        _swap(heap, pos, up)
        pos = up
    return size + 1


@njit(cache=True)
def _pop(heap: NDArray, hk: NDArray, size: int) -> int:
    """Move the smallest entry to row ``size − 1`` (read it there) and restore the heap on the rest; the new size."""
    last = size - 1
    hk[0], hk[last] = hk[last], hk[0]
    _swap(heap, 0, last)
    pos = 0
    while True:
        child = 2 * pos + 1
        if child >= last:
            break
        if child + 1 < last and _before(hk, heap, child + 1, child):
            child += 1
        if not _before(hk, heap, child, pos):
            break
        hk[pos], hk[child] = hk[child], hk[pos]
        _swap(heap, pos, child)
        pos = child
    return last


@njit(cache=True)
def _ordered_before(cost: NDArray, hyp: NDArray, values: NDArray, x: int, y: int) -> bool:
    """Output ``x`` sorts before ``y``: by cost, then hypothesis, then the matching lexicographically."""
    if cost[x] != cost[y]:
        return cost[x] < cost[y]
    if hyp[x] != hyp[y]:
        return hyp[x] < hyp[y]
    for a in range(values.shape[1]):
        if values[x, a] != values[y, a]:
            return values[x, a] < values[y, a]
    return False


@njit(cache=True)
def _pairable_rows(rows: NDArray, starts: NDArray, pairable: NDArray) -> tuple[NDArray, NDArray, int]:
    """Each hypothesis's rows that have a finite entry, and the most any hypothesis has (at least 1).

    A row with no finite entry can only miss in every subproblem: it is never live, never partitioned
    and never paired, so the search can leave it out (its value stays −1) and stays small.
    """
    n_hyp = starts.size - 1
    kept, kept_starts = np.empty(rows.size, np.int64), np.zeros(n_hyp + 1, np.int64)
    width, p = 1, 0
    for h in range(n_hyp):
        for a in range(starts[h], starts[h + 1]):
            if pairable[rows[a]]:
                kept[p] = rows[a]
                p += 1
        kept_starts[h + 1] = p
        width = max(width, p - kept_starts[h])
    return kept[:p], kept_starts, width


@njit(cache=True)
def k_best(cost: NDArray[np.float64], rows: NDArray[np.int64], starts: NDArray[np.int64],
           weights: NDArray[np.float64], k: int) -> tuple[NDArray, NDArray, NDArray, int]:
    """The ``k`` best (hypothesis, matching) pairs of the lazy search (module docstring).

    ``cost (n, m)`` has ``+inf`` where forbidden; hypothesis ``h`` holds rows ``rows[starts[h]:starts[h + 1]]``
    and weight ``weights[h]`` (its root's heap key is the weight plus each row's most negative entry, a lower
    bound, summed as numpy sums). Returns (costs ``(q,)``, hypotheses ``(q,)``, row → column ``(q, n)``, −1
    for rows unpaired or outside the hypothesis), ascending as :func:`_ordered_before`, and the number of
    subproblems solved (what the laziness saves; the tests count it).
    """
    n, m = cost.shape
    n_hyp = weights.size
    floor = np.zeros(n)
    pairable = np.zeros(n, np.bool_)
    for i in range(n):
        for j in range(m):
            floor[i] = min(floor[i], cost[i, j])
            pairable[i] |= cost[i, j] < np.inf
    bounds = np.empty(n_hyp)  # over every row: a row that cannot pair adds 0.0, but it shapes numpy's summation
    for h in range(n_hyp):
        bounds[h] = weights[h] + gather_sum(floor, rows, starts[h], starts[h + 1] - starts[h])
    rows, starts, width = _pairable_rows(rows, starts, pairable)
    cap = n_hyp + k * width + 1  # solves: the roots, plus at most `width` children per emitted solution
    heap, hk = np.empty((2 * cap, 4), np.int64), np.empty(2 * cap)
    size = 0
    for h in range(n_hyp):
        if np.isfinite(bounds[h]):
            size = _push(heap, hk, size, bounds[h], _ROOT, h, h, 0)
    node_int = np.empty((cap, 5), np.int64)  # hypothesis, split rows, parent, banned row, banned value
    node_fixed = np.zeros((cap, width), np.bool_)
    node_values = np.empty((cap, width), np.int64)
    node_split = np.empty((cap, width), np.int64)
    out_node, out_cost = np.empty(k, np.int64), np.empty(k)
    q, n_solved = _search(cost, rows, starts, weights, k, heap, hk, size, node_int, node_fixed, node_values, node_split,
                out_node, out_cost)
    out_hyp = np.empty(q, np.int64)
    for o in range(q):
        out_hyp[o] = node_int[out_node[o], 0]
    block = node_values[out_node[:q]]
    order = np.arange(q)
    for o in range(1, q):  # insertion sort: q <= k is small
        x = order[o]
        p = o
        while p > 0 and _ordered_before(out_cost, out_hyp, block, x, order[p - 1]):
            order[p] = order[p - 1]
            p -= 1
        order[p] = x
    full = np.full((q, n), -1, np.int64)
    for o in range(q):
        x = order[o]
        h = out_hyp[x]
        for a in range(starts[h + 1] - starts[h]):
            full[o, rows[starts[h] + a]] = block[x, a]
    return out_cost[order], out_hyp[order], full, n_solved


@njit(cache=True)
def _search(cost: NDArray, rows: NDArray, starts: NDArray, weights: NDArray, k: int, heap: NDArray, hk: NDArray,
            size: int, node_int: NDArray, node_fixed: NDArray, node_values: NDArray, node_split: NDArray,
            out_node: NDArray, out_cost: NDArray) -> tuple[int, int]:
    """Pop until ``k`` solutions are out: emit a solved node and push its partition, or solve an unsolved entry.

    Returns the number of solutions written to ``out_node`` / ``out_cost`` (in pop order) and of subproblems solved.
    """
    m, width = cost.shape[1], node_fixed.shape[1]
    allowed = np.empty((width, m), np.bool_)
    miss_ok, live = np.empty(width, np.bool_), np.empty(width, np.int64)
    col_used = np.empty(m, np.bool_)
    ban_row, ban_val = np.empty(node_int.shape[0], np.int64), np.empty(node_int.shape[0], np.int64)
    seq, n_nodes, q, n_solved = weights.size, 0, 0, 0
    while size > 0 and q < k:
        size = _pop(heap, hk, size)
        key, kind, pa, pb = hk[size], heap[size, 0], heap[size, 2], heap[size, 3]
        if kind == _SOLVED:
            out_node[q], out_cost[q] = pa, key
            q += 1
            for c in range(node_int[pa, 1]):
                size = _push(heap, hk, size, key, _CHILD, seq, pa, c)
                seq += 1
            continue
        node = n_nodes
        fixed, values = node_fixed[node], node_values[node]
        if kind == _ROOT:
            h, n_bans, base = pa, 0, values
            fixed[:] = False
            node_int[node, 2:] = -1
        else:
            h, base = node_int[pa, 0], node_values[pa]
            fixed[:] = node_fixed[pa]
            for c in range(pb):
                fixed[node_split[pa, c]] = True
            row = node_split[pa, pb]
            node_int[node, 2], node_int[node, 3], node_int[node, 4] = pa, row, base[row]
            n_bans, up = 0, node
            while up >= 0:  # the bans of every partition step up to the root
                if node_int[up, 3] >= 0:
                    ban_row[n_bans], ban_val[n_bans] = node_int[up, 3], node_int[up, 4]
                    n_bans += 1
                up = node_int[up, 2]
        n_solved += 1
        feasible, total, n_split = _solve(cost, rows, starts[h], starts[h + 1] - starts[h], fixed, base, ban_row,
                                          ban_val, n_bans, values, node_split[node], allowed, miss_ok, col_used, live)
        if not feasible:
            continue
        node_int[node, 0], node_int[node, 1] = h, n_split
        n_nodes += 1
        size = _push(heap, hk, size, weights[h] + total, _SOLVED, seq, node, 0)
        seq += 1
    return q, n_solved
