"""Input of the standard tracking metrics: per-frame ids and a GT × tracker similarity matrix.

This is the typed form of the per-sequence dict that TrackEval's metrics consume (``gt_ids``,
``tracker_ids``, ``similarity_scores``). Matching of boxes to similarities (IoU or any other score in
[0, 1]) and removal of distractors (DontCare, ignored classes) happen before: a metric sees only
which ids are present in each frame and how similar each GT/tracker pair is.

Ids are arbitrary integers. :func:`dense_ids` maps them to contiguous 0-based indices (in sorted id
order) so that the metrics can index accumulators with them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from framework.columns import read_only
from framework.errors import RecordError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def _frozen_ids(values: object, name: str, frame: int) -> IntArray:
    raw = np.asarray(values)
    if raw.size == 0:
        raw = raw.reshape(0).astype(np.int64)
    if raw.ndim != 1 or raw.dtype.kind not in "iu":
        raise RecordError(f"{name}[{frame}] must be a 1-D integer array; got {raw.dtype} of shape {raw.shape}")
    ids = np.array(raw, dtype=np.int64, copy=True)
    if len(np.unique(ids)) != len(ids):
        raise RecordError(f"{name}[{frame}] repeats an id: {ids.tolist()}")
    ids.flags.writeable = False
    return ids


def _check_unique_per_frame(per_frame: list[IntArray], name: str) -> None:
    """Raise :class:`RecordError` naming the first frame of ``per_frame`` that repeats an id."""
    for t, ids in enumerate(per_frame):
        if ids.ndim != 1 or ids.dtype != np.int64:
            raise RecordError(f"{name}[{t}] must be a 1-D int64 array; got {ids.dtype} of shape {ids.shape}")
    if not per_frame:
        return
    frame = np.repeat(np.arange(len(per_frame)), [len(ids) for ids in per_frame])
    ids = np.concatenate(per_frame)
    order = np.lexsort((ids, frame))
    same = (frame[order][1:] == frame[order][:-1]) & (ids[order][1:] == ids[order][:-1])
    if same.any():
        t = int(frame[order][1:][same][0])
        raise RecordError(f"{name}[{t}] repeats an id: {per_frame[t].tolist()}")


@dataclass(frozen=True, slots=True)
class SequenceMatches:
    """Per-frame ids and similarities of one sequence (one class), ready for metric evaluation.

    Attributes
    ----------
    gt_ids
        One ``(n_gt_t,)`` int64 array per frame: the ground-truth ids present in frame ``t``, each at
        most once. Ids need not be contiguous.
    tracker_ids
        One ``(n_trk_t,)`` int64 array per frame: the tracker ids present in frame ``t``.
    similarity
        One ``(n_gt_t, n_trk_t)`` float64 array per frame, in [0, 1] (IoU-like):
        ``similarity[t][i, j]`` compares ``gt_ids[t][i]`` with ``tracker_ids[t][j]``.

    The arrays are copied and made read-only on construction; the three lists must have one entry
    per frame. Empty frames are allowed (``similarity`` then has a zero-length axis). Inconsistent
    lists raise :class:`~framework.errors.RecordError`: the record is built by code, not read from a file.
    """

    gt_ids: list[IntArray]
    tracker_ids: list[IntArray]
    similarity: list[FloatArray]

    def __post_init__(self) -> None:
        n = len(self.gt_ids)
        if len(self.tracker_ids) != n or len(self.similarity) != n:
            raise RecordError(
                f"gt_ids, tracker_ids and similarity need one entry per frame; got {n}, "
                f"{len(self.tracker_ids)} and {len(self.similarity)}",
            )
        gt = [_frozen_ids(ids, "gt_ids", t) for t, ids in enumerate(self.gt_ids)]
        trk = [_frozen_ids(ids, "tracker_ids", t) for t, ids in enumerate(self.tracker_ids)]
        sims = []
        for t, (g, k, s) in enumerate(zip(gt, trk, self.similarity, strict=True)):
            sim = np.array(s, dtype=np.float64, copy=True)
            if sim.size == 0:
                sim = sim.reshape(len(g), len(k))
            if sim.shape != (len(g), len(k)):
                raise RecordError(f"similarity[{t}] must have shape {(len(g), len(k))}; got {sim.shape}")
            if not np.all(np.isfinite(sim)) or np.any((sim < 0) | (sim > 1)):
                raise RecordError(f"similarity[{t}] must be finite and lie in [0, 1]")
            sim.flags.writeable = False
            sims.append(sim)
        object.__setattr__(self, "gt_ids", gt)
        object.__setattr__(self, "tracker_ids", trk)
        object.__setattr__(self, "similarity", sims)

    @classmethod
    def from_arrays(cls, gt_ids: list[IntArray], tracker_ids: list[IntArray],
                    similarity: list[FloatArray]) -> SequenceMatches:
        """The same checks as the constructor, done once over the whole sequence instead of frame by frame.

        For the evaluation's own per-frame arrays (int64 ids, float64 similarities, made by the matcher and
        not written afterwards): they are not copied, only made read-only. Repeated ids and similarities
        outside [0, 1] still raise :class:`~framework.errors.RecordError`, naming the first bad frame.
        """
        n = len(gt_ids)
        if len(tracker_ids) != n or len(similarity) != n:
            raise RecordError(f"gt_ids, tracker_ids and similarity need one entry per frame; got {n}, "
                              f"{len(tracker_ids)} and {len(similarity)}")
        for name, per_frame in (("gt_ids", gt_ids), ("tracker_ids", tracker_ids)):
            _check_unique_per_frame(per_frame, name)
        for t, (g, k, sim) in enumerate(zip(gt_ids, tracker_ids, similarity, strict=True)):
            if sim.shape != (len(g), len(k)):
                raise RecordError(f"similarity[{t}] must have shape {(len(g), len(k))}; got {sim.shape}")
        flat = np.concatenate([s.reshape(-1) for s in similarity]) if n else np.zeros(0)
        if not np.all((flat >= 0) & (flat <= 1)):  # NaN fails both comparisons
            bad = next(t for t, s in enumerate(similarity) if not np.all((s >= 0) & (s <= 1)))
            raise RecordError(f"similarity[{bad}] must be finite and lie in [0, 1]")
        out = object.__new__(cls)
        object.__setattr__(out, "gt_ids", [read_only(a) for a in gt_ids])
        object.__setattr__(out, "tracker_ids", [read_only(a) for a in tracker_ids])
        object.__setattr__(out, "similarity", [read_only(a) for a in similarity])
        return out

    @property
    def num_frames(self) -> int:
        """Number of frames (timesteps)."""
        return len(self.gt_ids)

    @property
    def num_gt_dets(self) -> int:
        """Total number of GT detections over all frames."""
        return sum(len(ids) for ids in self.gt_ids)

    @property
    def num_tracker_dets(self) -> int:
        """Total number of tracker detections over all frames."""
        return sum(len(ids) for ids in self.tracker_ids)


class DenseIds(NamedTuple):
    """Ids of a :class:`SequenceMatches` remapped to contiguous 0-based indices.

    Attributes
    ----------
    gt
        Per frame, the index of each GT id in ``gt_values``.
    tracker
        Per frame, the index of each tracker id in ``tracker_values``.
    gt_values
        Sorted distinct GT ids (``num_gt_ids = len(gt_values)``).
    tracker_values
        Sorted distinct tracker ids.
    """

    gt: list[IntArray]
    tracker: list[IntArray]
    gt_values: IntArray
    tracker_values: IntArray


def _dense(per_frame: list[IntArray]) -> tuple[list[IntArray], IntArray]:
    if not per_frame:
        return [], np.zeros(0, np.int64)
    values, inverse = np.unique(np.concatenate(per_frame), return_inverse=True)
    splits = np.cumsum([len(ids) for ids in per_frame])[:-1]
    return [part.astype(np.int64) for part in np.split(inverse.reshape(-1), splits)], values


def dense_ids(seq: SequenceMatches) -> DenseIds:
    """Map the arbitrary ids of ``seq`` to contiguous indices ``0 .. num_ids - 1``.

    Parameters
    ----------
    seq
        The sequence.

    Returns
    -------
    DenseIds
        Per-frame index arrays (same order as ``seq.gt_ids`` / ``seq.tracker_ids``) and the sorted
        distinct ids they index.
    """
    gt, gt_values = _dense(seq.gt_ids)
    trk, trk_values = _dense(seq.tracker_ids)
    return DenseIds(gt, trk, gt_values, trk_values)
