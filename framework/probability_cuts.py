"""Probability cutoffs applied after the detection cache, so runs that differ only in a cutoff detect once.

Why: the paper table runs VoxelJones at its default cutoff (p > 0.03) and at the cutoff tuned on scenes
10–20 (p > 0.35), and the fused tracker with its camera batch at both cutoffs. Such a setting only drops
the detections of probability ≤ its value, as the last step of ``detect``: the detections at 0.35 are,
row for row and bit for bit, those at 0 with the others removed. A detector declares these settings
(:meth:`framework.api.Detector.probability_cutoffs`); the runner then stores each scene computed with
every declared cutoff at 0 (the *floor*) under a key that holds the floor settings, and serves every run
the floor detections cut at its own values. Computing at the floor costs what computing at the cutoff
costs for a detector that cuts last (VoxelJones scores every window either way).

A cut keeps the rows with ``probability > value`` in their order (``Detections.take``), as the built-in
detectors do. Why that is bit for bit the detector run at the cutoff: in each built-in detector the
probabilities are computed on the whole candidate set before the cut, and what follows the cut is
row-wise arithmetic on contiguous copies (ground height, frame change, covariances), whose result for a
row does not depend on which other rows are present. ``tests/framework/test_probability_cuts.py`` checks
it on real scene-0 frames for VoxelJones, mono3d (flat and lidar ground) and the fusion's camera batch;
the whole paper table computed this way equals the one computed per cutoff in every number and file.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from framework.types import Detections

#: The value every declared cutoff takes in a cache entry: probabilities lie in [0, 1], and a cut at
#: t ≥ 0 of the detections kept at p > 0 is the detections kept at p > t.
FLOOR = 0.0


@dataclass(frozen=True)
class ProbabilityCuts:
    """A detector's declared cutoffs, with the values of this run."""

    #: (setting path within ``detector.*``, this run's value, sensor of the batches it cuts or None for all)
    cuts: tuple[tuple[str, float, str | None], ...] = ()

    @classmethod
    def of(cls, declared: Mapping[str, tuple[float, str | None]]) -> ProbabilityCuts:
        """From :meth:`framework.api.Detector.probability_cutoffs` (path → (value, sensor))."""
        cuts = []
        for path, (value, sensor) in sorted(declared.items()):
            value = float(value)
            if not FLOOR <= value < 1:
                raise ValueError(f"probability cutoff {path}={value}: expected a value in [0, 1)")
            cuts.append((path, value, sensor))
        return cls(tuple(cuts))

    @property
    def active(self) -> bool:
        """True when some cutoff is above the floor (the cache entry then holds more than this run keeps)."""
        return any(value > FLOOR for _, value, _ in self.cuts)

    def floor_settings(self, settings: Mapping[str, Any]) -> dict[str, Any]:
        """``settings`` (the run's ``detector.*``) with every declared cutoff at :data:`FLOOR`."""
        out = copy.deepcopy(dict(settings))
        for path, _, _ in self.cuts:
            *parents, leaf = path.split(".")
            node = out
            for name in parents:
                child = node.get(name)
                node[name] = child = dict(child) if isinstance(child, Mapping) else {}
                node = child
            node[leaf] = FLOOR
        return out

    def threshold(self, sensor: str) -> float:
        """The highest cutoff that applies to batches of ``sensor``."""
        return max((value for _, value, only in self.cuts if only is None or only == sensor), default=FLOOR)

    def apply(self, batches: Sequence[Detections]) -> tuple[Detections, ...]:
        """Each batch with the rows of probability ≤ its threshold removed (order kept; untouched when none)."""
        out = []
        for batch in batches:
            threshold = self.threshold(batch.sensor)
            keep = batch.probability > threshold
            out.append(batch if threshold <= FLOOR or keep.all() else batch.take(np.flatnonzero(keep)))
        return tuple(out)
