"""The compiled MHT loops (``mht_kernels``) against the Python loops they replaced, exactly.

Why exact: the children's numbering decides the order in which they are updated, pruned and written back
into slots, and the weights are compared across hypotheses, so the kernels must reproduce the former
code's results to the bit and the index, not merely an equivalent set.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from plugins.trackers.pdfmht.mht_kernels import (
    children,
    first_distinct,
    merge,
    miss_probability,
    priors,
    prune_keep,
    split_children,
)


def _reference_children(results: list, member_rows: list, rows: NDArray, n_detections: int) -> tuple:
    """The former ``mht._children``: a dictionary of (slot, detection) keys in order of first appearance."""
    keys: dict[tuple[int, int], int] = {}
    child_members = []
    for _, h, row_to_col in results:
        members = []
        assigned = np.zeros(n_detections, bool)
        for r in member_rows[h]:
            j = int(row_to_col[r])
            if j >= 0:
                assigned[j] = True
            members.append(keys.setdefault((int(rows[r]), j), len(keys)))
        for j in np.flatnonzero(~assigned):
            members.append(keys.setdefault((-1, int(j)), len(keys)))
        child_members.append(members)
    key_array = np.array(list(keys), dtype=np.int64).reshape(-1, 2)
    membership = np.zeros((len(results), len(keys)), bool)
    for h, members in enumerate(child_members):
        membership[h, members] = True
    return key_array[:, 0], key_array[:, 1], membership


def _random_step(rng: np.random.Generator) -> tuple:
    """Slots, prior memberships and posterior (hypothesis, row → column) pairs as the tracker makes them."""
    n_slots, n_det = int(rng.integers(1, 30)), int(rng.integers(0, 8))
    rows = np.flatnonzero(rng.random(n_slots) < 0.6)
    members = (rng.random((int(rng.integers(1, 6)), n_slots)) < 0.7) & np.isin(np.arange(n_slots), rows)[None, :]
    row_of_slot = np.full(n_slots, -1)
    row_of_slot[rows] = np.arange(rows.size)
    member_rows = [row_of_slot[m] for m in members]
    results = []
    for _ in range(int(rng.integers(0, 10))):
        h = int(rng.integers(0, len(members)))
        row_to_col = np.full(rows.size, -1, np.int64)
        free = list(rng.permutation(n_det))
        for r in member_rows[h]:
            if free and rng.random() < 0.5:
                row_to_col[r] = free.pop()
        results.append((0.0, h, row_to_col))
    return n_slots, n_det, rows, members, row_of_slot, member_rows, results


@pytest.mark.parametrize("seed", range(4))
def test_children_and_priors_equal_the_former_loops(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(300):
        n_slots, n_det, rows, members, row_of_slot, member_rows, results = _random_step(rng)
        all_missed = rng.exponential(1.0, rows.size) * 10.0 ** rng.integers(-3, 3, rows.size)
        cost = rng.uniform(0.0, 5.0, len(members))
        flat, starts, weights = priors(members, row_of_slot, all_missed, cost)
        for h in range(len(members)):
            assert flat[starts[h]:starts[h + 1]].tolist() == member_rows[h].tolist()
            assert weights[h] == float(cost[h] + all_missed[member_rows[h]].sum())
        hyp = np.array([h for _, h, _ in results], np.int64)
        row_to_col = np.array([v for _, _, v in results], np.int64).reshape(len(results), rows.size)
        got = children(hyp, row_to_col, flat, starts, rows, n_slots, n_det)
        expected = _reference_children(results, member_rows, rows, n_det)
        for a, b in zip(got, expected, strict=True):
            assert a.shape == b.shape
            assert a.tolist() == b.tolist()


def test_first_distinct_equals_numpy_unique_merge() -> None:
    rng = np.random.default_rng(9)
    for _ in range(500):
        n, k = int(rng.integers(1, 12)), int(rng.integers(0, 5))
        members = rng.random((n, k)) < 0.5
        costs = rng.integers(0, 4, n).astype(float)
        order = np.argsort(costs, kind="stable")
        _, first = np.unique(members[order], axis=0, return_index=True)
        assert first_distinct(members, order).tolist() == np.sort(order[first]).tolist()


def test_prune_and_merge_kernels_equal_the_former_numpy() -> None:
    rng = np.random.default_rng(10)
    for _ in range(500):
        n, n_hyp, k = int(rng.integers(0, 40)), int(rng.integers(1, 8)), int(rng.integers(1, 20))
        weight = np.where(rng.random(n) < 0.3, 0.0, rng.integers(0, 4, n) / 4.0)  # ties and zeros
        support = rng.integers(1, 3, n).astype(float)
        exist = np.where(rng.random(n) < 0.2, 0.0, rng.random(n))
        w = weight * support * (exist > 0)
        expected = np.sort(np.argsort(-w, kind="stable")[:k])
        expected = expected[w[expected] > 0]
        keep = prune_keep(weight, support, exist, k)
        assert keep.tolist() == expected.tolist()
        membership = rng.random((n_hyp, n)) < 0.5
        costs = rng.integers(0, 3, n_hyp).astype(float) + 0.5
        members = np.zeros((n_hyp, k), bool)
        members[:, : len(keep)] = membership[:, keep]
        order = np.argsort(costs, kind="stable")
        _, first = np.unique(members[order], axis=0, return_index=True)
        chosen = np.sort(order[first])
        got_cost, got_members = merge(membership, keep, costs, k)
        assert got_cost.tolist() == (costs[chosen] - costs[chosen].min()).tolist()
        assert got_members.tolist() == members[chosen].tolist()


def test_split_children_equals_the_former_masks() -> None:
    rng = np.random.default_rng(11)
    for _ in range(200):
        n = int(rng.integers(0, 30))
        parent, det = rng.integers(-1, 5, n), rng.integers(-1, 4, n)
        source, matched, missed, new = split_children(parent, det)
        assert source.tolist() == np.maximum(parent, 0).tolist()
        assert matched.tolist() == np.flatnonzero((parent >= 0) & (det >= 0)).tolist()
        assert missed.tolist() == np.flatnonzero((parent >= 0) & (det < 0)).tolist()
        assert new.tolist() == np.flatnonzero(parent < 0).tolist()


def test_miss_probability_equals_the_former_numpy() -> None:
    rng = np.random.default_rng(12)
    for _ in range(100):
        n = int(rng.integers(1, 30))
        exist, detectability, vis = rng.random(n), rng.random(n), rng.random(n)
        exist[rng.random(n) < 0.2] = 1.0
        vis[rng.random(n) < 0.3] = 1.0
        detectability[rng.random(n) < 0.3] = 1.0
        rows = np.flatnonzero(rng.random(n) < 0.6)
        survive, row_of_slot = miss_probability(exist, detectability, vis, rows)
        rd = exist[rows] * detectability[rows]
        assert survive.tolist() == np.maximum(1.0 - rd * vis[rows], 1e-300).tolist()
        expected = np.full(n, -1)
        expected[rows] = np.arange(len(rows))
        assert row_of_slot.tolist() == expected.tolist()
