"""Tests of the PDFMHT best / k-best partial assignment (``plugins.trackers.pdfmht.murty``).

The reference is brute force: every partial one-to-one matching of a small matrix is enumerated,
so the k best are known exactly, ties included. Random matrices mix forbidden entries, positive
entries (never in the best matching but present further down) and integer costs (exact ties).
The hypothesis-oriented MHT is checked the same way, by merging each prior hypothesis's brute-force
list shifted by its weight. ``nrl-tracker`` (``pytcl``), a dev-only oracle, is compared when
installed.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from plugins.trackers.pdfmht.murty import best_assignment, mht_k_best, murty_k_best
from plugins.trackers.pdfmht.murty_search import k_best

TOL = 1e-9

# --------------------------------------------------------------------------------------------------
# Helpers


def all_matchings(cost: NDArray[np.float64]) -> list[tuple[float, tuple[int, ...]]]:
    """Every partial matching over the finite entries, as ``(cost, row_to_col)``, sorted."""
    n, m = cost.shape
    out: list[tuple[float, tuple[int, ...]]] = []

    def extend(i: int, used: frozenset[int], values: tuple[int, ...], total: float) -> None:
        if i == n:
            out.append((total, values))
            return
        extend(i + 1, used, (*values, -1), total)
        for j in range(m):
            if j not in used and np.isfinite(cost[i, j]):
                extend(i + 1, used | {j}, (*values, j), total + cost[i, j])

    extend(0, frozenset(), (), 0.0)
    return sorted(out)


def random_cost(rng: np.random.Generator, n: int, m: int, p_forbid: float, integer: bool) -> NDArray[np.float64]:
    """Costs in [-10, 5): about a third positive; integers give exact ties; some entries +inf."""
    cost = rng.integers(-10, 5, (n, m)).astype(float) if integer else rng.uniform(-10.0, 5.0, (n, m))
    cost[rng.random((n, m)) < p_forbid] = np.inf
    return cost


def check_matching(cost: NDArray[np.float64], total: float, row_to_col: NDArray[np.int64]) -> None:
    """``row_to_col`` is a valid partial matching over finite entries and ``total`` its cost."""
    n = cost.shape[0]
    assert row_to_col.shape == (n,)
    assert row_to_col.dtype == np.int64
    rows = np.flatnonzero(row_to_col >= 0)
    cols = row_to_col[rows]
    assert np.unique(cols).size == cols.size
    assert np.isfinite(cost[rows, cols]).all()
    assert total == pytest.approx(cost[rows, cols].sum(), abs=TOL)


def check_k_best(cost: NDArray[np.float64], result: list[tuple[float, NDArray[np.int64]]], k: int,
                 reference: list[tuple[float, tuple[int, ...]]]) -> None:
    """``result`` holds the k smallest costs of ``reference``; matchings too when no tie blurs them."""
    assert len(result) == min(k, len(reference))
    costs = np.array([c for c, _ in result])
    np.testing.assert_allclose(costs, [c for c, _ in reference[:k]], atol=TOL, rtol=0)
    assert np.all(np.diff(costs) >= -TOL)
    assert len({tuple(v.tolist()) for _, v in result}) == len(result)
    for total, values in result:
        check_matching(cost, total, values)
    ref_costs = np.array([c for c, _ in reference[: k + 1]])
    if ref_costs.size < 2 or np.diff(ref_costs).min() > TOL:  # no ties: the matchings are determined
        assert [tuple(v.tolist()) for _, v in result] == [v for _, v in reference[:k]]


# --------------------------------------------------------------------------------------------------
# murty_k_best


def test_murty_k_best_hand_example_with_tie() -> None:
    # matchings: {}=0, (0,0)=-5, (0,1)=-1, (1,0)=-4, (1,1)=2, (0,0)+(1,1)=-3, (0,1)+(1,0)=-5;
    # the two at -5 tie and come lexicographically ([0, -1] before [1, 0])
    cost = np.array([[-5.0, -1.0], [-4.0, 2.0]])
    result = murty_k_best(cost, 10)
    assert [(c, v.tolist()) for c, v in result] == [
        (-5.0, [0, -1]), (-5.0, [1, 0]), (-4.0, [-1, 0]), (-3.0, [0, 1]),
        (-1.0, [1, -1]), (0.0, [-1, -1]), (2.0, [-1, 1]),
    ]


@settings(max_examples=200, deadline=None)
@given(n=st.integers(0, 5), m=st.integers(0, 5), p_forbid=st.sampled_from([0.0, 0.3, 0.7]),
       integer=st.booleans(), k_fraction=st.floats(0.0, 1.2), seed=st.integers(0, 2**32 - 1))
def test_murty_k_best_equals_brute_force(n: int, m: int, p_forbid: float, integer: bool, k_fraction: float,
                                         seed: int) -> None:
    rng = np.random.default_rng(seed)
    cost = random_cost(rng, n, m, p_forbid, integer)
    reference = all_matchings(cost)
    k = max(1, round(k_fraction * len(reference)))
    check_k_best(cost, murty_k_best(cost, k), k, reference)


def test_murty_k_best_enumerates_every_matching() -> None:
    # a dense 4 × 3 matrix has Σ_r C(4,r)·C(3,r)·r! = 1 + 12 + 36 + 24 = 73 partial matchings
    cost = np.random.default_rng(0).uniform(-3.0, 3.0, (4, 3))
    result = murty_k_best(cost, 1000)
    assert len(result) == 73
    assert len({tuple(v.tolist()) for _, v in result}) == 73


def test_murty_k_best_forbidden_threshold() -> None:
    cost = np.array([[-1.0, 1e6, 999_999.0], [2e6, -2.0, np.inf]])
    result = murty_k_best(cost, 100, forbidden=1e6)
    pairs = {(i, int(j)) for _, v in result for i, j in enumerate(v) if j >= 0}
    assert pairs == {(0, 0), (0, 2), (1, 1)}
    assert len(result) == 6  # {} (0,0) (0,2) (1,1) (0,0)+(1,1) (0,2)+(1,1)
    assert result[-1][0] == pytest.approx(999_999.0)


def test_murty_k_best_degenerate_shapes() -> None:
    for shape in [(0, 0), (0, 3), (3, 0)]:
        result = murty_k_best(np.zeros(shape), 5)
        assert len(result) == 1
        assert result[0][0] == 0.0
        assert result[0][1].tolist() == [-1] * shape[0]
    all_forbidden = np.full((3, 2), np.inf)
    assert [(c, v.tolist()) for c, v in murty_k_best(all_forbidden, 5)] == [(0.0, [-1, -1, -1])]
    assert murty_k_best(np.zeros((2, 2)), 0) == []


def test_murty_k_best_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="NaN"):
        murty_k_best(np.array([[np.nan]]), 1)
    with pytest.raises(ValueError, match="-inf"):
        murty_k_best(np.array([[-np.inf]]), 1)
    with pytest.raises(ValueError, match="2-D"):
        murty_k_best(np.zeros(3), 1)
    with pytest.raises(ValueError, match="non-negative"):
        murty_k_best(np.zeros((2, 2)), -1)


def test_murty_k_best_deterministic_with_ties() -> None:
    rng = np.random.default_rng(5)
    cost = rng.integers(-3, 2, (6, 6)).astype(float)  # many exact ties
    first = murty_k_best(cost, 60)
    second = murty_k_best(cost.copy(), 60)
    assert [(c, v.tolist()) for c, v in first] == [(c, v.tolist()) for c, v in second]
    keys = [(c, tuple(v.tolist())) for c, v in first]
    assert keys == sorted(keys)  # by cost, then lexicographically


def test_murty_k_best_large_matrix_agrees_with_itself() -> None:
    # the k best of a 30 × 30 matrix are a prefix of its 2k best
    cost = random_cost(np.random.default_rng(7), 30, 30, 0.2, integer=False)
    short, long = murty_k_best(cost, 20), murty_k_best(cost, 40)
    assert [(c, v.tolist()) for c, v in short] == [(c, v.tolist()) for c, v in long[:20]]
    for total, values in long:
        check_matching(cost, total, values)


# --------------------------------------------------------------------------------------------------
# best_assignment


@settings(max_examples=100, deadline=None)
@given(n=st.integers(0, 5), m=st.integers(0, 5), p_forbid=st.sampled_from([0.0, 0.3, 0.7]),
       integer=st.booleans(), seed=st.integers(0, 2**32 - 1))
def test_best_assignment_equals_first_of_murty_and_brute_force(n: int, m: int, p_forbid: float, integer: bool,
                                                              seed: int) -> None:
    cost = random_cost(np.random.default_rng(seed), n, m, p_forbid, integer)
    total, values = best_assignment(cost)
    first_total, first_values = murty_k_best(cost, 1)[0]
    assert total == first_total
    assert values.tolist() == first_values.tolist()
    check_matching(cost, total, values)
    assert total == pytest.approx(all_matchings(cost)[0][0], abs=TOL)


@pytest.mark.parametrize("shape", [(30, 30), (40, 12), (12, 40)])
def test_best_assignment_equals_clipped_hungarian(shape: tuple[int, int]) -> None:
    # SPEC §1.7: clip costs at 0, run the Hungarian method, keep the pairs with negative cost
    rng = np.random.default_rng(sum(shape))
    cost = random_cost(rng, *shape, p_forbid=0.3, integer=False)
    clipped = np.minimum(np.where(np.isfinite(cost), cost, 0.0), 0.0)
    rows, cols = linear_sum_assignment(clipped)
    total, values = best_assignment(cost)
    check_matching(cost, total, values)
    assert total == pytest.approx(clipped[rows, cols].sum(), abs=TOL)
    assert (cost[values >= 0, values[values >= 0]] <= 0).all()


# --------------------------------------------------------------------------------------------------
# mht_k_best


def mht_brute_force(cost: NDArray[np.float64], hypotheses: list[tuple[float, NDArray[np.int64]]]) -> list[float]:
    """Sorted costs of every (hypothesis, matching of its rows) pair, weight included."""
    return sorted(w + c for w, rows in hypotheses for c, _ in all_matchings(cost[rows]))


@settings(max_examples=100, deadline=None)
@given(n=st.integers(0, 6), m=st.integers(0, 4), p_forbid=st.sampled_from([0.0, 0.3, 0.6]),
       integer=st.booleans(), k_fraction=st.floats(0.0, 1.2), seed=st.integers(0, 2**32 - 1))
def test_mht_k_best_equals_merged_brute_force(n: int, m: int, p_forbid: float, integer: bool, k_fraction: float,
                                              seed: int) -> None:
    rng = np.random.default_rng(seed)
    cost = random_cost(rng, n, m, p_forbid, integer)
    weights = rng.integers(0, 6, 3).astype(float) if integer else rng.uniform(0.0, 6.0, 3)
    hypotheses = [(float(w), np.sort(rng.choice(n, rng.integers(0, n + 1), replace=False))) for w in weights]
    reference = mht_brute_force(cost, hypotheses)
    k = max(1, round(k_fraction * len(reference)))
    result = mht_k_best(cost, hypotheses, k)
    assert len(result) == min(k, len(reference))
    np.testing.assert_allclose([c for c, _, _ in result], reference[:k], atol=TOL, rtol=0)
    assert len({(h, tuple(v.tolist())) for _, h, v in result}) == len(result)
    for total, h, values in result:
        weight, rows = hypotheses[h]
        outside = np.setdiff1d(np.arange(n), rows)
        assert (values[outside] == -1).all()
        check_matching(cost, total - weight, values)
    keys = [(c, h, tuple(v.tolist())) for c, h, v in result]
    assert keys == sorted(keys)


def test_mht_k_best_single_hypothesis_equals_murty() -> None:
    cost = random_cost(np.random.default_rng(11), 8, 6, 0.3, integer=False)
    rows = np.array([0, 2, 3, 5, 7])
    mht = mht_k_best(cost, [(4.5, rows)], 30)
    plain = murty_k_best(cost[rows], 30)
    assert len(mht) == len(plain)
    for (c_mht, h, v_mht), (c_plain, v_plain) in zip(mht, plain, strict=True):
        assert h == 0
        assert c_mht == pytest.approx(4.5 + c_plain, abs=TOL)
        assert v_mht[rows].tolist() == v_plain.tolist()


def test_mht_k_best_accepts_membership_masks() -> None:
    rng = np.random.default_rng(12)
    cost = random_cost(rng, 7, 5, 0.3, integer=False)
    masks = rng.random((3, 7)) < 0.6
    by_index = mht_k_best(cost, [(float(h), np.flatnonzero(mask)) for h, mask in enumerate(masks)], 25)
    by_mask = mht_k_best(cost, [(float(h), mask) for h, mask in enumerate(masks)], 25)
    assert [(c, h, v.tolist()) for c, h, v in by_index] == [(c, h, v.tolist()) for c, h, v in by_mask]


def test_mht_k_best_never_solves_hopeless_hypotheses() -> None:
    # a prior hypothesis whose weight exceeds every cost in the answer must cost no solve at all
    cost = random_cost(np.random.default_rng(13), 6, 6, 0.0, integer=False)
    rows = np.arange(6, dtype=np.int64)
    alone = k_best(cost, rows, np.array([0, 6]), np.zeros(1), 5)[3]
    three = np.concatenate([rows, rows, rows])
    _, hyps, _, solved = k_best(cost, three, np.array([0, 6, 12, 18]), np.array([0.0, 1e3, np.inf]), 5)
    assert set(hyps.tolist()) == {0}
    assert solved == alone
    assert k_best(cost, rows, np.array([0, 6]), np.zeros(1), 1)[3] == 1  # the best alone: no Murty child solved


def test_mht_k_best_rejects_bad_hypotheses() -> None:
    cost = np.zeros((3, 2))
    with pytest.raises(ValueError, match="outside"):
        mht_k_best(cost, [(0.0, np.array([0, 3]))], 2)
    with pytest.raises(ValueError, match="repeats"):
        mht_k_best(cost, [(0.0, np.array([1, 1]))], 2)
    with pytest.raises(ValueError, match="mask"):
        mht_k_best(cost, [(0.0, np.array([True, False]))], 2)
    with pytest.raises(ValueError, match="weight"):
        mht_k_best(cost, [(float("nan"), np.array([0]))], 2)


# --------------------------------------------------------------------------------------------------
# Oracle: nrl-tracker (pytcl), a dev-only dependency


@pytest.mark.parametrize(("n", "m", "k"), [(6, 6, 80), (10, 7, 60), (7, 12, 60), (20, 20, 60)])
def test_murty_k_best_equals_pytcl_oracle(n: int, m: int, k: int) -> None:
    kbest = pytest.importorskip("pytcl.assignment_algorithms.two_dimensional.kbest")
    rng = np.random.default_rng(100 * n + m)
    for _ in range(3):
        cost = random_cost(rng, n, m, 0.3, integer=False)
        # pytcl charges cost_of_non_assignment per unpaired row and column: 0 is our convention
        oracle = kbest.murty(cost, k, cost_of_non_assignment=0.0)
        result = murty_k_best(cost, k)
        assert len(result) == oracle.n_found
        np.testing.assert_allclose([c for c, _ in result], oracle.costs, atol=TOL, rtol=0)
        best = oracle.assignments[0]
        expected = np.full(n, -1)
        expected[best.row_indices] = best.col_indices
        assert result[0][1].tolist() == expected.tolist()
