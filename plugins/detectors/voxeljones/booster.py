"""A VoxelJones model as arrays: xgboost boosters converted to the BT630 format, and scored (SPEC §4.2).

Split from :mod:`.training` (issue 16: one job per module). Training produces xgboost boosters; this
module turns a booster's depth-3 trees into the model file's ``(splits, leaves)`` arrays
(:func:`booster_to_model`), checks the conversion against xgboost's own margins
(:func:`conversion_error`), and scores anchors with a model — the reference scorer
(:func:`score_anchor_grid`) and the fast numba one (:func:`tree_contributions`) with the per-tree
cascade thresholds (:func:`cascade_thresholds`). :mod:`.training` mines hard negatives with these.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import xgboost as xgb
from numba import njit, prange
from numpy.typing import ArrayLike, NDArray
from scipy.stats import rankdata

from plugins.detectors.voxeljones import training_data as td

FloatArray = NDArray[np.float64]

#: Internal nodes and leaves of a full depth-3 tree.
DEPTH, N_INTERNAL, N_LEAVES = 3, 7, 8
#: A rejected window scores this + the index of the rejecting tree (SPEC §4.2).
REJECT_SCORE = -50.0
#: Box written for internal nodes below an early xgboost leaf: both its children carry the same
#: leaf value, so it never changes a score; a real 8-voxel box keeps every reader's O(1) path.
DUMMY_BOX = (0, 0, 0, 2, 2, 2)



def model_arrays(model: Mapping[str, ArrayLike]) -> tuple[NDArray[np.int64], FloatArray]:
    """``(splits (T, 8, 6) int64, leaves (T, 9) float64)`` of a model mapping (dict or ``np.load`` result)."""
    try:
        splits = np.asarray(model["splits"])
        leaves = np.asarray(model["leaves"], dtype=np.float64)
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"a VoxelJones model needs arrays 'splits' and 'leaves' ({exc})") from None
    if splits.ndim != 3 or splits.shape[1:] != (8, 6) or leaves.shape != (len(splits), 9):
        raise ValueError(f"VoxelJones model: expected splits (T, 8, 6) and leaves (T, 9), got "
                         f"{splits.shape} and {leaves.shape}")
    splits = splits.astype(np.int64)
    td.check_boxes(splits.reshape(-1, 6))
    return splits, leaves


def score_anchor_grid(occupancy: ArrayLike, model: Mapping[str, ArrayLike], use_thresholds: bool = True) -> float:
    """Score of one anchor's ``(48, 32, 20)`` bool occupancy, exactly as the cascade defines it.

    Pure NumPy on purpose (the reference the fast paths are tested against): build the integral
    volume by three cumulative sums; per tree, walk 3 levels from the root, going to child
    2n + 1 when node n's box holds at least one occupied voxel and to 2n + 2 otherwise, add
    ``leaves[t, node − 7]``; with ``use_thresholds``, return −50 + t as soon as the cumulative
    score falls below ``leaves[t, 8]``.
    """
    occ = np.asarray(occupancy, dtype=bool)
    if occ.shape != (td.N_U, td.N_V, td.N_Z):
        raise ValueError(f"occupancy must have shape ({td.N_U}, {td.N_V}, {td.N_Z}), got {occ.shape}")
    splits, leaves = model_arrays(model)
    g = np.zeros((td.N_U + 1, td.N_V + 1, td.N_Z + 1), dtype=np.int64)
    g[1:, 1:, 1:] = occ.astype(np.int64).cumsum(0).cumsum(1).cumsum(2)
    score = 0.0
    for t in range(len(splits)):
        node = 0
        for _ in range(DEPTH):
            u0, v0, z0, u1, v1, z1 = (int(x) for x in splits[t, node])
            count = (g[u1, v1, z1] - g[u0, v1, z1] - g[u1, v0, z1] - g[u1, v1, z0]
                     + g[u0, v0, z1] + g[u0, v1, z0] + g[u1, v0, z0] - g[u0, v0, z0])
            node = 2 * node + 1 if count > 0 else 2 * node + 2
        score += float(leaves[t, node - N_INTERNAL])
        if use_thresholds and score < leaves[t, 8]:
            return REJECT_SCORE + t
    return score


def tree_contributions(columns: NDArray[np.int32], model: Mapping[str, ArrayLike]) -> FloatArray:
    """``(A, T)`` leaf value of every tree for every sample (``columns (A, 48, 32)``), no thresholds."""
    splits, leaves = model_arrays(model)
    columns = np.ascontiguousarray(columns, dtype=np.int32)
    if columns.ndim != 3 or columns.shape[1:] != (td.N_U, td.N_V):
        raise ValueError(f"voxel columns must have shape (A, {td.N_U}, {td.N_V}), got {columns.shape}")
    out = np.zeros((len(columns), len(splits)))
    _contributions_kernel(columns, np.ascontiguousarray(splits), np.ascontiguousarray(leaves), out)
    return out


@njit(cache=True, parallel=True)
def _contributions_kernel(columns: NDArray, splits: NDArray, leaves: NDArray, out: NDArray) -> None:
    n = columns.shape[0]
    n_chunks = min(n, 64)
    for c in prange(n_chunks):
        g = np.empty((td.N_U + 1, td.N_V + 1, td.N_Z + 1), dtype=np.int32)
        for a in range(c * n // n_chunks, (c + 1) * n // n_chunks):
            td.integral_volume(columns[a], g)
            for t in range(splits.shape[0]):
                node = 0
                for _ in range(DEPTH):
                    b = splits[t, node]
                    present = td.box_count(g, b[0], b[1], b[2], b[3], b[4], b[5]) > 0
                    node = 2 * node + 1 if present else 2 * node + 2
                out[a, t] = leaves[t, node - N_INTERNAL]


def cascade_scores(contributions: FloatArray, thresholds: ArrayLike) -> FloatArray:
    """``(A,)`` cascade scores from ``(A, T)`` tree contributions: the sum, or −50 + t if rejected at tree t."""
    cum = np.cumsum(contributions, axis=1)
    below = cum < np.asarray(thresholds, dtype=np.float64)[None, :]
    rejected = below.any(axis=1)
    first = np.argmax(below, axis=1)
    return np.where(rejected, REJECT_SCORE + first, cum[:, -1])


def cascade_thresholds(cumulative: FloatArray, cull_fraction: float) -> FloatArray:
    """Per-tree thresholds from positives' ``(N, T)`` cumulative scores (SPEC §4.4 step 7).

    After tree t, among the positives still alive, the threshold is their
    ``cull_fraction · N / N_alive`` quantile, so each tree culls about ``cull_fraction`` of all N
    (more than all would be impossible: the quantile is clipped to 1, which culls all but the best).
    """
    n, n_trees = cumulative.shape
    out = np.empty(n_trees)
    alive = np.ones(n, dtype=bool)
    for t in range(n_trees):
        scores = cumulative[alive, t]
        if len(scores) == 0:
            out[t] = -np.inf
            continue
        q = min(cull_fraction * n / len(scores), 1.0)
        out[t] = float(np.quantile(scores, q, method="lower")) if q > 0 else -np.inf
        alive &= cumulative[:, t] >= out[t]
    # A finite value keeps the file readable by strict loaders: no positive was ever below it.
    return np.where(np.isfinite(out), out, REJECT_SCORE)


# ---------------------------------------------------------------------------------------------------
# xgboost → BT630
# ---------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class HeapTree:
    """One xgboost tree as a full depth-3 heap.

    Attributes
    ----------
    features
        ``(7,)`` feature index of every internal node, −1 where xgboost stopped early (dummy box).
    leaf_values
        ``(8,)`` leaf values in heap order (node 7 + i).
    leaf_ids
        ``(8,)`` xgboost node id of each heap leaf (an early leaf fills several heap leaves).
    """

    features: NDArray[np.int64]
    leaf_values: FloatArray
    leaf_ids: NDArray[np.int64]


def heap_tree(tree: Mapping) -> HeapTree:
    """Convert one tree of ``booster.get_dump(dump_format="json")`` to a full depth-3 heap.

    xgboost's left branch ("yes") is ``x < split_condition``. For a 0/1 feature the "present" child
    (heap 2n + 1) is therefore "no" when 0 < condition ≤ 1. A leaf reached above depth 3 is copied
    into every heap leaf below it, and the nodes in between get the dummy box (feature −1).

    Raises
    ------
    ValueError
        A tree deeper than 3, a feature name that is not ``f<index>``, or a split that does not
        separate 0 from 1.
    """
    features = np.full(N_INTERNAL, -1, dtype=np.int64)
    values = np.zeros(N_LEAVES)
    ids = np.zeros(N_LEAVES, dtype=np.int64)

    def fill(node: Mapping, heap: int, depth: int) -> None:
        if "leaf" in node:
            span = 1 << (DEPTH - depth)
            first = (heap + 1) * span - 1 - N_INTERNAL  # leftmost heap leaf below this node
            values[first:first + span] = float(node["leaf"])
            ids[first:first + span] = int(node["nodeid"])
            return
        if depth >= DEPTH:
            raise ValueError(f"xgboost tree deeper than {DEPTH} (node {node.get('nodeid')})")
        name = str(node["split"])
        if not (name.startswith("f") and name[1:].isdigit()):
            raise ValueError(f"xgboost split on feature {name!r}: expected f<index> (train without names)")
        cond = float(node["split_condition"])
        if not 0.0 < cond <= 1.0:
            raise ValueError(f"xgboost split condition {cond} does not separate binary 0 from 1")
        features[heap] = int(name[1:])
        children = {int(c["nodeid"]): c for c in node["children"]}
        fill(children[int(node["no"])], 2 * heap + 1, depth + 1)  # x >= cond: box occupied, "present"
        fill(children[int(node["yes"])], 2 * heap + 2, depth + 1)

    fill(tree, 0, 0)
    return HeapTree(features, values, ids)


def booster_trees(booster: xgb.Booster) -> list[HeapTree]:
    """Every tree of ``booster`` as a :class:`HeapTree`."""
    return [heap_tree(json.loads(text)) for text in booster.get_dump(dump_format="json")]


def booster_intercept(booster: xgb.Booster) -> float:
    """Margin-scale intercept of a binary:logistic booster: logit(base_score)."""
    config = json.loads(booster.save_config())
    text = str(config["learner"]["learner_model_param"]["base_score"]).strip("[]")
    p = float(text)
    return math.log(p / (1.0 - p))


def booster_to_model(booster: xgb.Booster, boxes: NDArray[np.int64], thresholds: ArrayLike | None = None
                     ) -> dict[str, NDArray]:
    """BT630-layout arrays of ``booster`` whose feature f is box ``boxes[f]`` (SPEC §4.2).

    The intercept is folded into tree 0's leaves. ``thresholds`` default to −50 (never reject).
    """
    trees = booster_trees(booster)
    splits = np.zeros((len(trees), 8, 6), dtype=np.int64)
    leaves = np.zeros((len(trees), 9))
    for t, tree in enumerate(trees):
        for n in range(N_INTERNAL):
            f = tree.features[n]
            splits[t, n] = boxes[f] if f >= 0 else DUMMY_BOX
        leaves[t, :N_LEAVES] = tree.leaf_values
    if len(trees):
        leaves[0, :N_LEAVES] += booster_intercept(booster)
    leaves[:, 8] = REJECT_SCORE if thresholds is None else np.asarray(thresholds, dtype=np.float64)
    return {"splits": splits, "leaves": leaves}


def conversion_error(booster: xgb.Booster, model: Mapping[str, NDArray], columns: NDArray[np.int32],
                     features: NDArray[np.uint8]) -> dict[str, float]:
    """How far the converted model is from xgboost on samples (``columns`` and their ``features``).

    Returns the largest |margin difference| and the fraction of (sample, tree) pairs whose leaf
    differs from xgboost's (must be 0: routing is discrete, only float32 summation may differ).
    """
    dm = xgb.DMatrix(features.astype(np.float32))
    margin = booster.predict(dm, output_margin=True).astype(np.float64)
    leaf_ids = booster.predict(dm, pred_leaf=True).astype(np.int64).reshape(len(features), -1)
    contrib = tree_contributions(columns, model)
    trees = booster_trees(booster)
    mine = _heap_leaf_ids(columns, model, trees)
    return {"max_abs_margin_diff": float(np.abs(contrib.sum(axis=1) - margin).max()) if len(margin) else 0.0,
            "leaf_mismatch_fraction": float((mine != leaf_ids).mean()) if len(margin) else 0.0}


def _heap_leaf_ids(columns: NDArray[np.int32], model: Mapping[str, NDArray], trees: list[HeapTree]
                   ) -> NDArray[np.int64]:
    """``(A, T)`` xgboost leaf id reached by each sample in the converted trees (pure NumPy routing)."""
    splits, _ = model_arrays(model)
    occ = td.columns_to_occupancy(columns).astype(np.int32)
    g = np.zeros((len(occ), td.N_U + 1, td.N_V + 1, td.N_Z + 1), dtype=np.int32)
    g[:, 1:, 1:, 1:] = occ.cumsum(1).cumsum(2).cumsum(3)
    out = np.empty((len(occ), len(trees)), dtype=np.int64)
    rows = np.arange(len(occ))
    for t, tree in enumerate(trees):
        node = np.zeros(len(occ), dtype=np.int64)
        for _ in range(DEPTH):
            b = splits[t][node]
            u0, v0, z0, u1, v1, z1 = (b[:, i] for i in range(6))
            count = (g[rows, u1, v1, z1] - g[rows, u0, v1, z1] - g[rows, u1, v0, z1] - g[rows, u1, v1, z0]
                     + g[rows, u0, v0, z1] + g[rows, u0, v1, z0] + g[rows, u1, v0, z0] - g[rows, u0, v0, z0])
            node = np.where(count > 0, 2 * node + 1, 2 * node + 2)
        out[:, t] = tree.leaf_ids[node - N_INTERNAL]
    return out


# ---------------------------------------------------------------------------------------------------
# Statistics
# ---------------------------------------------------------------------------------------------------

def roc_auc(positive_scores: ArrayLike, negative_scores: ArrayLike) -> float:
    """Area under the ROC curve (Mann–Whitney, ties count ½); NaN if either side is empty."""
    pos = np.asarray(positive_scores, dtype=np.float64).ravel()
    neg = np.asarray(negative_scores, dtype=np.float64).ravel()
    if len(pos) == 0 or len(neg) == 0:
        return float("nan")
    ranks = rankdata(np.concatenate([pos, neg]))
    return float((ranks[:len(pos)].sum() - len(pos) * (len(pos) + 1) / 2) / (len(pos) * len(neg)))


