"""The metric interface: what a metric is given (:class:`MetricInputs`) and what it declares (:class:`MetricSpec`).

Why one prepared record for every metric: the paper's protocol matches estimates to ground truth once and
chooses one score threshold, and every metric of a run (paper, CLEAR, HOTA, IDF1, a plugin's own) must be
computed from those same matches at that same threshold, or the numbers of one row would describe different
estimates. :func:`framework.evaluation.evaluate.evaluate_scenes` prepares the record and calls each registered
metric (:mod:`framework.evaluation.metrics.registry`) on it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

from framework.estimates import EstimateTable
from framework.evaluation.metrics.clear import clear_metrics
from framework.evaluation.metrics.data import SequenceMatches
from framework.evaluation.metrics.hota import hota_metrics
from framework.evaluation.metrics.paper import Curves, Records
from framework.evaluation.prepare import EvalParams, FrameMatches
from framework.ground_truth import GroundTruth
from framework.types import Calibration


@dataclass(frozen=True)
class SceneData:
    """What the evaluation needs of one scene."""

    sequence: int
    first_frame: int
    end_frame: int  #: exclusive
    labels: dict[int, GroundTruth]
    calibration: Calibration
    estimates: EstimateTable
    predictions: EstimateTable | None = None


@dataclass(frozen=True)
class MetricInputs:
    """Everything one evaluation prepared, shared by every metric.

    Attributes
    ----------
    scenes, params
        The evaluated scenes and the evaluation policy.
    matches, records
        Per scene: the frame matches (:func:`framework.evaluation.prepare.match_sequence`) and their paper
        records (:func:`framework.evaluation.metrics.paper.sequence_records`).
    all_records, curves
        The records of every scene together and their threshold sweep.
    operating_point
        The paper's numbers at the run's threshold (best, or fixed): ``mota``, ``threshold``, ``tp``, ...
    fixed_threshold
        The fixed threshold asked for, or None (the paper's protocol: the best one).
    standard
        Per scene, the ids and similarities of scored ground truth and of the estimates kept at the run's
        threshold: the input of CLEAR, HOTA and IDF1.
    prediction_records, prediction_curves
        The same for the predictions (panel 4), None when no scene has any.
    """

    scenes: Sequence[SceneData]
    params: EvalParams
    matches: Sequence[Sequence[FrameMatches]]
    records: Sequence[Records]
    all_records: Records
    curves: Curves
    operating_point: Mapping[str, Any]
    fixed_threshold: float | None
    standard: Sequence[SequenceMatches]
    prediction_records: Records | None = None
    prediction_curves: Curves | None = None

    @cached_property
    def hota_parts(self) -> list[dict[str, Any]]:
        """:func:`hota_metrics` of each scene, computed once: the HOTA metric and the per-unit sums both use it."""
        return [hota_metrics(s) for s in self.standard]

    @cached_property
    def clear_parts(self) -> list[dict[str, Any]]:
        """:func:`clear_metrics` of each scene, computed once: the CLEAR metric and the per-scene results use it."""
        return [clear_metrics(s, self.params.iou_threshold) for s in self.standard]


@dataclass(frozen=True)
class MetricSpec:
    """A metric of ``metrics.json``: ``compute(inputs)`` returns some of ``keys`` with their values.

    Attributes
    ----------
    name
        Stable and unique (a plugin's metric may not reuse a framework name).
    compute
        Called once per evaluation with the shared :class:`MetricInputs`; returns a mapping from keys of
        :attr:`keys` to JSON-serialisable values. A key may be left out (the prediction metric has nothing
        to say without predictions), an undeclared one is an error.
    keys
        The keys it contributes to ``metrics.json``; no two metrics may declare the same key.
    summary
        One line for listings.
    """

    name: str
    compute: Callable[[MetricInputs], Mapping[str, Any]]
    keys: tuple[str, ...] = field(default_factory=tuple)
    summary: str = ""


__all__ = ["MetricInputs", "MetricSpec", "SceneData"]
