"""Per-unit counts of a run (``metrics.json["per_scene_sums"]`` and ``["per_block"]``), for the bootstrap intervals.

(Runs written before per-scene results existed stored the scene sums under ``per_scene``; that key now holds
the readable per-scene table of :mod:`framework.evaluation.scene_results`, and the readers accept both.)

The headline MOTA and HOTA of a run are ratios of sums over the evaluated frames. Both keep exactly the
same value when their sums are first taken over *units* (scenes, or blocks of frames within a scene) and
then added up, so storing the per-unit sums lets :mod:`framework.reports.uncertainty` resample units and
recompute the metric without re-running anything.

**MOTA units.** At the run's chosen score threshold τ (``metrics["threshold"]``, the best of the sweep),
each unit stores ``n_gt`` (scored ground truth), ``tp``, ``fp``, ``fn = n_gt − tp`` and ``ids``, counted
exactly as the paper's MOTA counts them (:mod:`framework.evaluation.metrics.paper`: an estimate is kept when its
score is ≥ τ, an ID switch is charged to the frame where it happens and depends on the previous frame
only). ``MOTA = 100·(2·Σtp − Σ(tp + fp) − Σids) / Σn_gt`` — the same integer expression as
:func:`~framework.evaluation.metrics.paper.sweep`, so it is bit-identical to ``metrics["mota"]``. τ is held fixed:
it is the run's operating point, and MOTA is flat near its maximum, so re-optimising τ in each resample
would change an interval little while making the units no longer additive.

**HOTA units.** HOTA combines across sequences additively (TrackEval's ``combine_sequences``, our
:func:`~framework.evaluation.metrics.hota.combine_hota`): per localisation threshold α, the sums of
``TP``, ``FN``, ``FP`` and of the association numerator ``AssA_sum`` (Σ over true positives of the
alignment ``A(c) = c / (n_i + n_j − c)`` of their (GT, track) pair). Each scene stores these four 19-vectors
as :func:`~framework.evaluation.metrics.hota.hota_metrics` returned them, so recombining the ten scenes
with :func:`hota_from_sums` reproduces ``metrics["hota"]``.

**Blocks** are :data:`BLOCK_FRAMES` consecutive evaluated frames of one scene (the last block of a
scene may be shorter). They exist for runs on a single scene (the real-against-simulated table, scene
0), where scenes cannot be resampled. MOTA counts split by frame exactly. Association does not: the
alignment of a (GT, track) pair is a property of the whole sequence. A block's HOTA sums are therefore
*conditional* on the sequence's association: each true positive (found by HOTA's own per-frame
matching) is charged to its frame together with its pair's whole-sequence ``A(c)``. The blocks then add
up to the scene's sums exactly for ``TP/FN/FP`` and to float rounding for ``AssA_sum``, and resampling
blocks measures how much the result depends on *which frames* were scored, not how association would
change on another sequence. Per-block HOTA sums are written only for runs of fewer than
:data:`MIN_SCENES` scenes (the only runs whose intervals resample blocks), which keeps ``metrics.json`` of
a ten-scene run small (per-block MOTA counts, 5 integers a block, are always written).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from framework.assignment import linear_sum_assignment
from framework.evaluation.metrics.data import SequenceMatches, dense_ids
from framework.evaluation.metrics.hota import ALPHAS, EPS
from framework.evaluation.metrics.paper import Records
from framework.evaluation.prepare import FrameMatches

#: Frames per block (1 s at 10 Hz): three times PointRCNN's mean miss streak (3.25 frames, README "How
#: persistent are a detector's failures?") and ten times the one-frame reach of the ID-switch rule, yet short
#: enough to give scene 0 (153 frames, scored cars only in frames 100–152) 16 blocks, 6 of them with scored
#: cars. 20-frame blocks leave it 3 such blocks, whose resamples (10 distinct ones) cannot make a 95 % interval.
BLOCK_FRAMES = 10
#: A run with at least this many scenes is bootstrapped over scenes; below it over blocks within scenes.
#: With n units the bootstrap has C(2n − 1, n) distinct resamples: 35 for n = 4 — too few for the 2.5 %
#: and 97.5 % percentiles — and 126 for n = 5.
MIN_SCENES = 5
#: Per-unit MOTA counts (integers).
MOTA_FIELDS = ("n_gt", "tp", "fp", "fn", "ids")
#: Per-unit HOTA sums, each one value per α of :data:`~framework.evaluation.metrics.hota.ALPHAS`.
HOTA_FIELDS = ("hota_tp", "hota_fn", "hota_fp", "hota_assa_sum")
UNIT_NOTE = ("per-unit sums for bootstrap intervals (framework.evaluation.units): MOTA counts at the run's "
             "threshold (fn = n_gt - tp; ids as the paper counts them) and HOTA's per-alpha TP, FN, FP, AssA_sum; "
             "summing the units and recombining gives mota and hota")


def frame_mota_counts(matches: Sequence[FrameMatches], records: Records, threshold: float) -> dict[str, NDArray]:
    """Per-frame ``n_gt, tp, fp, fn, ids`` of one sequence at score threshold ``threshold``.

    ``records`` must be :func:`~framework.evaluation.metrics.paper.sequence_records` of ``matches``: one record per
    estimate not matched to ignored ground truth, frame after frame, which is how each record finds its frame.
    ``threshold = inf`` keeps nothing (a run whose best MOTA is reporting nothing).
    """
    per_frame = np.array([int((~m.est_is_ignored).sum()) for m in matches], dtype=np.int64)
    if int(per_frame.sum()) != len(records.score):
        raise ValueError(f"{len(records.score)} records for {int(per_frame.sum())} kept estimates")
    frame = np.repeat(np.arange(len(matches)), per_frame)
    kept = records.score >= threshold
    n = len(matches)
    n_gt = np.array([len(m.gt_track_id) for m in matches], dtype=np.int64)
    tp = np.bincount(frame[kept & records.tp], minlength=n).astype(np.int64)
    count = np.bincount(frame[kept], minlength=n).astype(np.int64)
    ids = np.bincount(frame[kept & records.switch], minlength=n).astype(np.int64)
    return {"n_gt": n_gt, "tp": tp, "fp": count - tp, "fn": n_gt - tp, "ids": ids}


def frame_hota_sums(seq: SequenceMatches) -> dict[str, NDArray]:
    """Per-frame, per-α ``hota_tp, hota_fn, hota_fp`` and conditional ``hota_assa_sum`` of one sequence.

    The matching is HOTA's (:func:`~framework.evaluation.metrics.hota.hota_metrics`: global alignment, then
    a per-frame Hungarian assignment on alignment × similarity); each true positive is charged
    ``c / max(1, n_i + n_j − c)`` of its pair, with the whole-sequence counts (see the module docstring).
    Arrays have shape ``(n_frames, len(ALPHAS))``; summed over frames they equal ``hota_metrics``' sums.
    """
    n_frames, n_alpha = seq.num_frames, len(ALPHAS)
    out = {"hota_tp": np.zeros((n_frames, n_alpha), np.int64), "hota_fn": np.zeros((n_frames, n_alpha), np.int64),
           "hota_fp": np.zeros((n_frames, n_alpha), np.int64), "hota_assa_sum": np.zeros((n_frames, n_alpha))}
    gt_per_frame = np.array([len(g) for g in seq.gt_ids], dtype=np.int64)
    trk_per_frame = np.array([len(t) for t in seq.tracker_ids], dtype=np.int64)
    if seq.num_tracker_dets == 0 or seq.num_gt_dets == 0:
        out["hota_fn"][:] = gt_per_frame[:, None]
        out["hota_fp"][:] = trk_per_frame[:, None]
        return out

    ids = dense_ids(seq)
    gt_count = np.zeros((len(ids.gt_values), 1))
    trk_count = np.zeros((1, len(ids.tracker_values)))
    soft = np.zeros((len(ids.gt_values), len(ids.tracker_values)))
    for gt, trk, sim in zip(ids.gt, ids.tracker, seq.similarity, strict=True):
        denom = sim.sum(0)[np.newaxis, :] + sim.sum(1)[:, np.newaxis] - sim
        soft[gt[:, np.newaxis], trk[np.newaxis, :]] += np.divide(sim, denom, out=np.zeros_like(sim), where=denom > EPS)
        gt_count[gt] += 1
        trk_count[0, trk] += 1
    alignment = soft / (gt_count + trk_count - soft)

    frames, alphas, gis, tjs = [], [], [], []
    for t, (gt, trk, sim) in enumerate(zip(ids.gt, ids.tracker, seq.similarity, strict=True)):
        if len(gt) == 0 or len(trk) == 0:
            continue
        rows, cols = linear_sum_assignment(-(alignment[gt[:, np.newaxis], trk[np.newaxis, :]] * sim))
        is_tp = sim[rows, cols][np.newaxis, :] >= ALPHAS[:, np.newaxis] - EPS
        out["hota_tp"][t] = is_tp.sum(1)
        a_idx, m_idx = np.nonzero(is_tp)
        frames.append(np.full(len(a_idx), t))
        alphas.append(a_idx)
        gis.append(gt[rows[m_idx]])
        tjs.append(trk[cols[m_idx]])
    out["hota_fn"] = gt_per_frame[:, None] - out["hota_tp"]
    out["hota_fp"] = trk_per_frame[:, None] - out["hota_tp"]
    if frames:
        frame, alpha, gi, tj = (np.concatenate(x) for x in (frames, alphas, gis, tjs))
        match_count = np.zeros((n_alpha, len(ids.gt_values), len(ids.tracker_values)))
        np.add.at(match_count, (alpha, gi, tj), 1)
        c = match_count[alpha, gi, tj]
        np.add.at(out["hota_assa_sum"], (frame, alpha), c / np.maximum(1, gt_count[gi, 0] + trk_count[0, tj] - c))
    return out


def _blocks(n_frames: int) -> NDArray[np.int64]:
    """Block index of each frame of a scene."""
    return np.arange(n_frames) // BLOCK_FRAMES


def _lists(values: dict[str, Any]) -> dict[str, Any]:
    """Arrays as JSON-ready (nested) lists of Python numbers."""
    return {k: np.asarray(v).tolist() for k, v in values.items()}


def unit_counts(scenes: Sequence[Any], matches: Sequence[Sequence[FrameMatches]], records: Sequence[Records],
                standard: Sequence[SequenceMatches], hota_parts: Sequence[dict[str, Any]], threshold: float
                ) -> dict[str, dict[str, Any]]:
    """``{"per_scene_sums": ..., "per_block": ...}`` of one evaluation (column lists, one entry per unit).

    Parameters
    ----------
    scenes
        The evaluated scenes (``sequence``, ``first_frame``, ``end_frame``).
    matches, records
        Per scene, the frame matches and their paper records.
    standard, hota_parts
        Per scene, the HOTA input at the run's threshold and :func:`hota_metrics` of it.
    threshold
        The run's score threshold (``inf``: nothing reported).
    """
    with_block_hota = len(scenes) < MIN_SCENES
    scene_cols: dict[str, list] = {k: [] for k in ("sequence", "first_frame", "end_frame", *MOTA_FIELDS, *HOTA_FIELDS)}
    block_cols: dict[str, list] = {k: [] for k in ("sequence", "first_frame", "end_frame", *MOTA_FIELDS)}
    if with_block_hota:
        block_cols.update({k: [] for k in HOTA_FIELDS})
    for scene, m, rec, seq, hota in zip(scenes, matches, records, standard, hota_parts, strict=True):
        mota = frame_mota_counts(m, rec, threshold)
        scene_cols["sequence"].append(int(scene.sequence))
        scene_cols["first_frame"].append(int(scene.first_frame))
        scene_cols["end_frame"].append(int(scene.end_frame))
        for key in MOTA_FIELDS:
            scene_cols[key].append(int(mota[key].sum()))
        for key, source in zip(HOTA_FIELDS, ("TP", "FN", "FP", "AssA_sum"), strict=True):
            scene_cols[key].append(np.asarray(hota[source]).tolist())

        block = _blocks(len(m))
        n_blocks = int(block[-1]) + 1 if len(block) else 0
        starts = scene.first_frame + np.arange(n_blocks) * BLOCK_FRAMES
        block_cols["sequence"] += [int(scene.sequence)] * n_blocks
        block_cols["first_frame"] += starts.tolist()
        block_cols["end_frame"] += np.minimum(starts + BLOCK_FRAMES, scene.end_frame).tolist()
        for key in MOTA_FIELDS:
            block_cols[key] += np.bincount(block, weights=mota[key], minlength=n_blocks).astype(np.int64).tolist()
        if with_block_hota:
            sums = frame_hota_sums(seq)
            for key in HOTA_FIELDS:
                per_block = np.zeros((n_blocks, len(ALPHAS)), sums[key].dtype)
                np.add.at(per_block, block, sums[key])
                block_cols[key] += per_block.tolist()
    return {"per_scene_sums": {"note": UNIT_NOTE, **scene_cols},
            "per_block": {"note": UNIT_NOTE, "block_frames": BLOCK_FRAMES, **_lists(block_cols)}}


# --------------------------------------------------------------------------------------------------
# Recombination (vectorised over any leading axes: one row per bootstrap resample)


def mota_from_counts(n_gt: NDArray, tp: NDArray, fp: NDArray, ids: NDArray) -> NDArray[np.float64]:
    """MOTA in percent from summed counts, as :func:`~framework.evaluation.metrics.paper.sweep` computes it.

    The integer numerator ``2·tp − (tp + fp) − ids`` and the division by ``max(n_gt, 1)`` are those of
    ``sweep``, so on the run's totals this is bit-identical to ``metrics["mota"]``.
    """
    n_gt, tp, fp, ids = (np.asarray(x, dtype=np.int64) for x in (n_gt, tp, fp, ids))
    return 100.0 * ((2 * tp - (tp + fp) - ids) / np.maximum(n_gt, 1))


def hota_from_sums(tp: NDArray, fn: NDArray, fp: NDArray, assa_sum: NDArray, key: str = "hota"
                   ) -> NDArray[np.float64]:
    """HOTA (or ``deta``, ``assa``) in percent from per-α sums (last axis α), as ``combine_hota`` computes it."""
    tp, fn, fp = (np.asarray(x, dtype=np.int64) for x in (tp, fn, fp))
    det = tp / np.maximum(1, tp + fn + fp)
    ass = np.asarray(assa_sum, dtype=np.float64) / np.maximum(1, tp)
    per_alpha = {"hota": lambda: np.sqrt(det * ass), "deta": lambda: det, "assa": lambda: ass}[key]()
    return 100.0 * per_alpha.mean(axis=-1)


def recombine(units: dict[str, Any], key: str) -> float:
    """``key`` (``mota``, ``hota``, ``deta``, ``assa``) summed over every unit of ``per_scene_sums`` / ``per_block``."""
    if key == "mota":
        return float(mota_from_counts(*(np.sum(units[k]) for k in ("n_gt", "tp", "fp", "ids"))))
    sums = [np.sum(np.asarray(units[k]), axis=0) for k in HOTA_FIELDS]
    return float(hota_from_sums(*sums, key=key))
