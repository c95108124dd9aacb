"""HOTA: Higher Order Tracking Accuracy, with its detection (DetA), association (AssA) and
localisation (LocA) components.

Source: J. Luiten, A. Ošep, P. Dendorfer, P. Torr, A. Geiger, L. Leal-Taixé and B. Leibe, "HOTA: A
Higher Order Metric for Evaluating Multi-Object Tracking", IJCV 129, 2021 (arXiv 2009.07736, 2020),
§5 and §7; conventions (matching score, guards against zero division) follow TrackEval's ``HOTA``
class, which is used as a test oracle.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from framework.assignment import forced_pairs, linear_sum_assignment
from framework.evaluation.metrics.data import DenseIds, SequenceMatches, dense_ids

#: Tolerance of the threshold tests, as in TrackEval (machine epsilon of float64).
EPS = float(np.finfo(float).eps)
#: Localisation thresholds α = 0.05, 0.10, …, 0.95 (19 values), generated exactly as TrackEval does.
ALPHAS = np.arange(0.05, 0.99, 0.05)
#: Floor of LocA's numerator and denominator (TrackEval): LocA is 1 at an α without any TP.
LOCA_FLOOR = 1e-10

#: Per-α accumulators summed by :func:`combine_hota`.
SUM_FIELDS = ("TP", "FN", "FP", "AssA_sum", "AssRe_sum", "AssPr_sum", "LocA_sum")
#: Per-α scores; ``<name>_alpha`` holds the array and ``<name>`` its mean over α.
SCORE_FIELDS = ("HOTA", "DetA", "AssA", "LocA", "DetRe", "DetPr", "AssRe", "AssPr")


def hota_metrics(seq: SequenceMatches) -> dict[str, Any]:
    """HOTA and its sub-metrics of one sequence, at each α in :data:`ALPHAS` and averaged over α.

    1. Global alignment of GT and tracker ids (paper §7, "Matching"): :func:`_alignment`.
    2. Per frame, the Hungarian algorithm maximises ``Σ A_ij · s_ij`` over one-to-one pairs (one
       matching shared by all α). At each α, a matched pair is a TP if ``s_ij >= α − eps``;
       the other GT are FN, the other tracker detections FP.
    3. Association (paper §5): with ``c_ij(α)`` the number of TPs between ids i and j,
       ``TPA = c``, ``FNA = n_i − c``, ``FPA = n_j − c`` for each TP, so
       ``AssA = Σ_TP A(c) / TP`` with ``A(c) = c / (n_i + n_j − c)``, i.e.
       ``AssA = Σ_ij c_ij² / (n_i + n_j − c_ij) / max(1, TP)``; likewise
       ``AssRe = Σ c_ij² / n_i / max(1, TP)`` and ``AssPr = Σ c_ij² / n_j / max(1, TP)``.
    4. ``DetA = TP / max(1, TP + FN + FP)``, ``DetRe = TP / max(1, TP + FN)``,
       ``DetPr = TP / max(1, TP + FP)``, ``HOTA_α = sqrt(DetA_α · AssA_α)`` and
       ``LocA_α = max(1e-10, Σ_TP s_ij) / max(1e-10, TP)`` (so 1, not 0, at an α without TP).
    5. Each reported score is the mean of its 19 per-α values (paper eq. 6 for HOTA).

    Parameters
    ----------
    seq
        Per-frame ids and similarities.

    Returns
    -------
    dict
        ``alpha`` (the 19 thresholds); per-α int64 arrays ``TP, FN, FP``; per-α float arrays
        ``AssA_sum, AssRe_sum, AssPr_sum, LocA_sum`` (numerators, needed by :func:`combine_hota`);
        for each of ``HOTA, DetA, AssA, LocA, DetRe, DetPr, AssRe, AssPr`` the per-α array under
        ``<name>_alpha`` and its mean over α (float) under ``<name>``.
    """
    n_alpha = len(ALPHAS)
    res: dict[str, Any] = {
        "TP": np.zeros(n_alpha, dtype=np.int64),
        "FN": np.zeros(n_alpha, dtype=np.int64),
        "FP": np.zeros(n_alpha, dtype=np.int64),
    }
    for key in ("AssA_sum", "AssRe_sum", "AssPr_sum", "LocA_sum"):
        res[key] = np.zeros(n_alpha)
    if seq.num_tracker_dets == 0 or seq.num_gt_dets == 0:
        res["FN"][:] = seq.num_gt_dets
        res["FP"][:] = seq.num_tracker_dets
        return _final_fields(res)

    ids = dense_ids(seq)
    alignment, gt_count, trk_count = _alignment(ids, seq)
    match_count = _match_frames(res, ids, seq, alignment)
    c2 = match_count * match_count
    res["AssA_sum"] = (c2 / np.maximum(1, gt_count + trk_count - match_count)).sum((1, 2))
    res["AssRe_sum"] = (c2 / np.maximum(1, gt_count)).sum((1, 2))
    res["AssPr_sum"] = (c2 / np.maximum(1, trk_count)).sum((1, 2))
    return _final_fields(res)


def _alignment(ids: DenseIds, seq: SequenceMatches) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The global alignment score ``A`` of every (GT id, tracker id) pair, with each id's frame count.

    Per frame, the soft IoU of pair (i, j) is ``s_ij / (Σ_k s_ik + Σ_k s_kj − s_ij)`` (0 when the
    denominator is ≤ eps). Summed over frames it gives ``P_ij``, and with ``n_i``, ``n_j`` the numbers of
    frames containing GT id ``i``, tracker id ``j``, the alignment score is ``A_ij = P_ij / (n_i + n_j − P_ij)``.
    Returns ``A`` (n_gt_ids, n_trk_ids), ``n_i`` as a column and ``n_j`` as a row.
    """
    num_gt_ids, num_trk_ids = len(ids.gt_values), len(ids.tracker_values)
    gt_count = np.zeros((num_gt_ids, 1))
    trk_count = np.zeros((1, num_trk_ids))
    soft_matches = np.zeros((num_gt_ids, num_trk_ids))
    for gt, trk, sim in zip(ids.gt, ids.tracker, seq.similarity, strict=True):
        denom = sim.sum(0)[np.newaxis, :] + sim.sum(1)[:, np.newaxis] - sim
        soft_iou = np.divide(sim, denom, out=np.zeros_like(sim), where=denom > EPS)
        soft_matches[gt[:, np.newaxis], trk[np.newaxis, :]] += soft_iou
        gt_count[gt] += 1
        trk_count[0, trk] += 1
    return soft_matches / (gt_count + trk_count - soft_matches), gt_count, trk_count


def _match_frames(res: dict[str, Any], ids: DenseIds, seq: SequenceMatches, alignment: np.ndarray) -> np.ndarray:
    """Step 2 of :func:`hota_metrics`: add each α's TP, FN, FP and ``LocA_sum`` to ``res``; return ``c_ij(α)``.

    ``c_ij(α)`` (n_alpha, n_gt_ids, n_trk_ids) counts the TPs between GT id i and tracker id j at α.
    """
    match_count = np.zeros((len(ALPHAS), len(ids.gt_values), len(ids.tracker_values)))
    for gt, trk, sim in zip(ids.gt, ids.tracker, seq.similarity, strict=True):
        if len(gt) == 0 or len(trk) == 0:
            res["FN"] += len(gt)
            res["FP"] += len(trk)
            continue
        score = alignment[gt[:, np.newaxis], trk[np.newaxis, :]] * sim
        rows, cols = _hota_matches(score, sim)
        matched_sim = sim[rows, cols]
        is_tp = matched_sim[np.newaxis, :] >= ALPHAS[:, np.newaxis] - EPS  # (n_alpha, n_matched)
        num_tp = is_tp.sum(1)
        res["TP"] += num_tp
        res["FN"] += len(gt) - num_tp
        res["FP"] += len(trk) - num_tp
        res["LocA_sum"] += (is_tp * matched_sim).sum(1)
        a_idx, m_idx = np.nonzero(is_tp)
        match_count[a_idx, gt[rows[m_idx]], trk[cols[m_idx]]] += 1  # (α, i, j) triples are distinct
    return match_count


def _hota_matches(score: np.ndarray, sim: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The maximum-``score`` assignment's pairs, as far as they can count: without the solver when forced.

    Forced: the positive scores form a matching that already covers every row or every column. Every
    optimum then holds exactly these pairs (the solver returns min(rows, columns) pairs, so it has no
    zero-score pair to add), and they come in row order, as the solver gives them: the same arrays, so
    the same sums. Otherwise the solver decides.
    """
    pairs = forced_pairs(score > 0)
    if pairs is not None and len(pairs[0]) == min(score.shape):
        return pairs
    return linear_sum_assignment(-score)


def _final_fields(res: dict[str, Any]) -> dict[str, Any]:
    """Add the per-α scores and their means (see :func:`hota_metrics` for the formulas)."""
    tp, fn, fp = res["TP"], res["FN"], res["FP"]
    res["alpha"] = ALPHAS.copy()
    per_alpha = {
        "DetA": tp / np.maximum(1, tp + fn + fp),
        "DetRe": tp / np.maximum(1, tp + fn),
        "DetPr": tp / np.maximum(1, tp + fp),
        "AssA": res["AssA_sum"] / np.maximum(1, tp),
        "AssRe": res["AssRe_sum"] / np.maximum(1, tp),
        "AssPr": res["AssPr_sum"] / np.maximum(1, tp),
        "LocA": np.maximum(LOCA_FLOOR, res["LocA_sum"]) / np.maximum(LOCA_FLOOR, tp),
    }
    per_alpha["HOTA"] = np.sqrt(per_alpha["DetA"] * per_alpha["AssA"])
    for name in SCORE_FIELDS:
        res[f"{name}_alpha"] = per_alpha[name]
        res[name] = float(per_alpha[name].mean())
    return res


def combine_hota(results: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Combine per-sequence :func:`hota_metrics` results (TrackEval ``combine_sequences``).

    The per-α counts ``TP, FN, FP`` and numerators ``AssA_sum, AssRe_sum, AssPr_sum, LocA_sum`` are
    summed over sequences and the scores are recomputed from the sums with the formulas of
    :func:`hota_metrics`. This equals TrackEval's TP-weighted average of per-sequence AssA and LocA.

    Parameters
    ----------
    results
        Per-sequence results.

    Returns
    -------
    dict
        The same keys as :func:`hota_metrics`.
    """
    n_alpha = len(ALPHAS)
    res: dict[str, Any] = {}
    for key in SUM_FIELDS:
        dtype = np.int64 if key in ("TP", "FN", "FP") else np.float64
        res[key] = np.sum([r[key] for r in results], axis=0, dtype=dtype) if results else np.zeros(n_alpha, dtype)
    return _final_fields(res)
