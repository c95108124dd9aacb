"""The one state record of PDFMHT: every per-object quantity as an array over fixed object slots.

Why one record: the tracker, the association (single hypothesis or MHT) and the sensor updates all
read and write the same objects. With each field a numpy array over slots (struct of arrays), every
rule is vectorised over objects, and the MHT can build its child objects with one :meth:`Slots.take`
and write the survivors back with one :meth:`Slots.assign`, whatever fields a role adds. A slot with
existence 0 is free.

Fields: ``mean (K, 7)`` and ``cov (K, 7, 7)`` (SPEC §1.2), ``label`` (0 = not yet reported),
existence ``exist``, ``genuity``, ``detectability``, the score statistics ``count``, ``score_rms``,
``stationary`` (SPEC §1.5), the camera range ``bias`` (fusion, SPEC §5.1) and one detectability chain
per laser in ``lasers`` (fusion, SPEC §5.3). ``next_label`` is the sequence's label counter.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

#: The per-slot array fields and the value of a free slot.
FIELDS = {"exist": 0.0, "genuity": 1.0, "detectability": 1.0, "count": 0.0, "score_rms": 1.0, "stationary": 1.0,
          "bias": 1.0}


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

    def kill(self, slots: NDArray) -> None:
        """Free ``slots``."""
        self.exist[slots] = 0.0

    def take(self, index: NDArray) -> Slots:
        """A new record whose slot ``i`` is a copy of slot ``index[i]`` (indices may repeat: MHT children)."""
        out = Slots.__new__(Slots)
        out.mean, out.cov, out.label = self.mean[index], self.cov[index], self.label[index]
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
        for name in FIELDS:
            getattr(self, name)[:n] = getattr(other, name)
        self.lasers = {sensor: np.concatenate([d, np.ones(self.capacity - n)]) for sensor, d in other.lasers.items()}
        self.next_label = other.next_label
