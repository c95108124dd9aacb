"""The one state record of PDFMHT: every per-object quantity as an array over fixed object slots.

Why one record: the tracker, the association (single hypothesis or MHT) and the sensor updates all
read and write the same objects. With each field a numpy array over slots (struct of arrays), every
rule is vectorised over objects, and the MHT can build its child objects with one :meth:`Slots.take`
and write the survivors back with one :meth:`Slots.assign`, whatever fields a role adds. A slot with
existence 0 is free.

Fields: ``mean (K, 7)`` and ``cov (K, 7, 7)`` (SPEC §1.2), ``label`` (0 = not yet reported),
existence ``exist``, ``genuity``, ``detectability``, the score statistics ``count``, ``score_rms``,
``stationary`` (SPEC §1.5), the camera range ``bias`` (fusion, SPEC §5.1) and one detectability chain
per laser in ``lasers`` (fusion, SPEC §5.3), and ``outline (K, 6)``: what the output carries beside the BEV
state, centre height, half height and image box x1, y1, x2, y2 (:mod:`.heights`; NaN where none).
``next_label`` is the sequence's label counter.

The per-frame reads of the report (:meth:`Slots.reported_slots`, :meth:`Slots.report_rows`) are numba
kernels: one call each instead of a chain of numpy masks and fancy-index copies (issue 17).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

#: The per-slot array fields and the value of a free slot.
FIELDS = {"exist": 0.0, "genuity": 1.0, "detectability": 1.0, "count": 0.0, "score_rms": 1.0, "stationary": 1.0,
          "bias": 1.0}

_NO_MEMBER = np.zeros(0, np.bool_)


@njit(cache=True)
def _select(exist: NDArray, genuity: NDArray, cutoff: float, member: NDArray, use_member: bool) -> NDArray:
    """Slots (ascending) with existence > 0 and existence·genuity > ``cutoff`` (and ``member``, if used)."""
    n = 0
    for k in range(exist.shape[0]):
        if exist[k] > 0 and exist[k] * genuity[k] > cutoff and (not use_member or member[k]):
            n += 1
    out = np.empty(n, np.int64)
    n = 0
    for k in range(exist.shape[0]):
        if exist[k] > 0 and exist[k] * genuity[k] > cutoff and (not use_member or member[k]):
            out[n] = k
            n += 1
    return out


@njit(cache=True)
def _where_alive(exist: NDArray, alive: bool) -> NDArray:
    """Slots (ascending) with existence > 0 (``alive``) or not."""
    n = 0
    for k in range(exist.shape[0]):
        if (exist[k] > 0) == alive:
            n += 1
    out = np.empty(n, np.int64)
    n = 0
    for k in range(exist.shape[0]):
        if (exist[k] > 0) == alive:
            out[n] = k
            n += 1
    return out


@njit(cache=True)
def report_rows_kernel(label: NDArray, mean: NDArray, exist: NDArray, genuity: NDArray, rows: NDArray, next_label: int,
                 ids: NDArray, bev: NDArray, score: NDArray) -> int:
    """Label the unlabelled ``rows`` in order from ``next_label``; fill their ids, boxes and r·g; the next label."""
    for i in range(rows.shape[0]):
        k = rows[i]
        if label[k] == 0:
            label[k] = next_label
            next_label += 1
        ids[i] = label[k]
        for j in range(5):
            bev[i, j] = mean[k, j]
        score[i] = exist[k] * genuity[k]
    return next_label


class Slots:
    """Fixed-capacity object slots; every field an array over slots (module docstring)."""

    def __init__(self, capacity: int) -> None:
        self.lasers: dict[str, NDArray] = {}
        self.reset(capacity)

    def reset(self, capacity: int | None = None) -> None:
        """Empty every slot (a new sequence); ``capacity`` changes the number of slots."""
        k = self.capacity if capacity is None else capacity
        self.mean = np.zeros((k, 7))
        self.cov = np.tile(np.eye(7), (k, 1, 1))
        self.label = np.zeros(k, np.int64)
        self.outline = np.full((k, 6), np.nan)
        for name, value in FIELDS.items():
            setattr(self, name, np.full(k, value))
        self.lasers = {}
        self.next_label = 1

    @property
    def capacity(self) -> int:
        """Number of slots."""
        return len(self.exist)

    @property
    def alive(self) -> NDArray[np.bool_]:
        """Slots holding an object."""
        return self.exist > 0

    @property
    def reported_score(self) -> NDArray[np.float64]:
        """P(exists and genuine) of every slot."""
        return self.exist * self.genuity

    def live_slots(self) -> NDArray:
        """Slots holding an object, ascending (``np.flatnonzero(alive)`` in one call)."""
        return _where_alive(self.exist, True)

    def free_slots(self) -> NDArray:
        """Free slots, ascending."""
        return _where_alive(self.exist, False)

    def reported_slots(self, cutoff: float, member: NDArray | None = None) -> NDArray:
        """Alive slots with existence·genuity above ``cutoff`` (and in ``member (K,)`` if given), ascending."""
        if member is None:
            return _select(self.exist, self.genuity, cutoff, _NO_MEMBER, False)
        return _select(self.exist, self.genuity, cutoff, member, True)

    def report_rows(self, rows: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        """(labels, boxes ``(n, 5)``, existence·genuity) of ``rows``; unlabelled rows get the next labels, in order."""
        n = len(rows)
        ids, bev, score = np.empty(n, np.int64), np.empty((n, 5)), np.empty(n)
        self.next_label = report_rows_kernel(self.label, self.mean, self.exist, self.genuity, rows, self.next_label,
                                       ids, bev, score)
        return ids, bev, score

    def kill(self, slots: NDArray) -> None:
        """Free ``slots``."""
        self.exist[slots] = 0.0

    def take(self, index: NDArray) -> Slots:
        """A new record whose slot ``i`` is a copy of slot ``index[i]`` (indices may repeat: MHT children)."""
        out = Slots.__new__(Slots)
        out.mean, out.cov, out.label = self.mean[index], self.cov[index], self.label[index]
        out.outline = self.outline[index]
        for name in FIELDS:
            setattr(out, name, getattr(self, name)[index])
        out.lasers = {sensor: d[index] for sensor, d in self.lasers.items()}
        out.next_label = self.next_label
        return out

    def assign(self, other: Slots) -> None:
        """Make this record ``other`` placed in the first slots, the remaining slots free; capacity is kept."""
        n = other.capacity
        self.reset()
        self.mean[:n], self.cov[:n], self.label[:n] = other.mean, other.cov, other.label
        self.outline[:n] = other.outline
        for name in FIELDS:
            getattr(self, name)[:n] = getattr(other, name)
        self.lasers = {sensor: np.concatenate([d, np.ones(self.capacity - n)]) for sensor, d in other.lasers.items()}
        self.next_label = other.next_label
