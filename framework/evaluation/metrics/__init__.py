"""The metrics of a run: the paper's, and the standard ones computed from per-frame GT × tracker similarities.

- :mod:`~framework.evaluation.metrics.paper`: the paper's threshold sweep, four panels, MOTA and MOTP.
- :mod:`~framework.evaluation.metrics.base`: the metric interface (:class:`MetricSpec`, :class:`MetricInputs`).
- :mod:`~framework.evaluation.metrics.registry`: the framework's metrics and the ``persistbench_metrics`` hook.
- :mod:`~framework.evaluation.metrics.data`: the input record :class:`SequenceMatches`.
- :mod:`~framework.evaluation.metrics.clear`: CLEAR MOT (MOTA, MOTP, IDSW) with MT/PT/ML and Frag.
- :mod:`~framework.evaluation.metrics.hota`: HOTA, DetA, AssA, LocA.
- :mod:`~framework.evaluation.metrics.identity`: IDF1, IDR, IDP.

Of the standard ones, each ``*_metrics(seq)`` evaluates one sequence and each ``combine_*(results)`` sums
the counts of several sequences and recomputes the ratios, as TrackEval's ``combine_sequences`` does.
"""

from __future__ import annotations

from framework.evaluation.metrics.clear import clear_metrics, combine_clear
from framework.evaluation.metrics.data import SequenceMatches, dense_ids
from framework.evaluation.metrics.hota import ALPHAS, combine_hota, hota_metrics
from framework.evaluation.metrics.identity import combine_identity, identity_metrics

__all__ = [
    "ALPHAS",
    "SequenceMatches",
    "clear_metrics",
    "combine_clear",
    "combine_hota",
    "combine_identity",
    "dense_ids",
    "hota_metrics",
    "identity_metrics",
]
