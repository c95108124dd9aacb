"""Identity metrics: IDF1, IDR, IDP from a global one-to-one matching of GT ids to tracker ids.

Source: E. Ristani, F. Solera, R. Zou, R. Cucchiara and C. Tomasi, "Performance Measures and a Data
Set for Multi-Target, Multi-Camera Tracking", ECCV Workshops 2016, §4. Conventions (threshold test,
zero-division guards) follow TrackEval's ``Identity`` class, which is used as a test oracle.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from framework.assignment import linear_sum_assignment
from framework.evaluation.metrics.data import SequenceMatches, dense_ids

#: Integer fields, summed by :func:`combine_identity`.
COUNT_FIELDS = ("IDTP", "IDFN", "IDFP")


def identity_metrics(seq: SequenceMatches, threshold: float = 0.5) -> dict[str, Any]:
    """Identity metrics of one sequence.

    Let ``m_ij`` be the number of frames in which GT id ``i`` and tracker id ``j`` are both present
    with ``s_ij >= threshold`` (no epsilon here, unlike CLEAR and HOTA in TrackEval). Each GT id is
    matched to at most one tracker id and vice versa, maximising ``IDTP = Σ_matched m_ij``
    (Ristani et al. 2016, eq. 1–3: minimising IDFN + IDFP is the same problem, because both equal a
    constant minus IDTP), solved with :func:`scipy.optimize.linear_sum_assignment`. Then

        IDFN = n_gt_dets − IDTP,   IDFP = n_tracker_dets − IDTP,
        IDR = IDTP / max(1, IDTP + IDFN),   IDP = IDTP / max(1, IDTP + IDFP),
        IDF1 = IDTP / max(1, IDTP + 0.5·IDFN + 0.5·IDFP).

    Parameters
    ----------
    seq
        Per-frame ids and similarities.
    threshold
        Minimum similarity for a GT/tracker pair to count as the same object in a frame.

    Returns
    -------
    dict
        ``IDTP, IDFN, IDFP`` (int) and ``IDF1, IDR, IDP`` (float).
    """
    ids = dense_ids(seq)
    overlap = np.zeros((len(ids.gt_values), len(ids.tracker_values)), dtype=np.int64)
    for gt, trk, sim in zip(ids.gt, ids.tracker, seq.similarity, strict=True):
        rows, cols = np.nonzero(sim >= threshold)
        overlap[gt[rows], trk[cols]] += 1  # pairs are distinct within a frame
    rows, cols = linear_sum_assignment(overlap, maximize=True)
    idtp = int(overlap[rows, cols].sum())
    res: dict[str, Any] = {"IDTP": idtp, "IDFN": seq.num_gt_dets - idtp, "IDFP": seq.num_tracker_dets - idtp}
    return _final_fields(res)


def _final_fields(res: dict[str, Any]) -> dict[str, Any]:
    """Add IDR, IDP and IDF1 (see :func:`identity_metrics` for the formulas)."""
    idtp, idfn, idfp = res["IDTP"], res["IDFN"], res["IDFP"]
    res["IDR"] = idtp / max(1.0, idtp + idfn)
    res["IDP"] = idtp / max(1.0, idtp + idfp)
    res["IDF1"] = idtp / max(1.0, idtp + 0.5 * idfn + 0.5 * idfp)
    return res


def combine_identity(results: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Combine per-sequence :func:`identity_metrics` results (TrackEval ``combine_sequences``).

    ``IDTP, IDFN, IDFP`` are summed over sequences (each sequence keeps its own id matching) and the
    ratios recomputed with the formulas of :func:`identity_metrics`.

    Parameters
    ----------
    results
        Per-sequence results.

    Returns
    -------
    dict
        The same keys as :func:`identity_metrics`.
    """
    res: dict[str, Any] = {key: int(sum(r[key] for r in results)) for key in COUNT_FIELDS}
    return _final_fields(res)
