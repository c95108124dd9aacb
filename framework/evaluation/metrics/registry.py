"""The framework's metrics and their table, like :mod:`framework.modes` for commands.

Each built-in metric is a small function of the shared :class:`~framework.evaluation.metrics.base.MetricInputs`;
:data:`FRAMEWORK_METRICS` lists them in the order their keys are written. A plugin adds its own through the
``persistbench_metrics`` hook (:mod:`framework.api`); :func:`metric_registry` puts both in one name-keyed
table, and :func:`compute_metrics` runs every metric of it, so ``evaluate_scenes`` knows no metric by name.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from functools import lru_cache
from typing import Any

from framework.errors import ConfigError, PluginError
from framework.evaluation.metrics.base import MetricInputs, MetricSpec
from framework.evaluation.metrics.clear import combine_clear
from framework.evaluation.metrics.hota import combine_hota
from framework.evaluation.metrics.identity import combine_identity, identity_metrics
from framework.evaluation.scene_results import scene_results
from framework.evaluation.units import unit_counts

PAPER_KEYS = ("n_gt", "n_vehicles", "mota", "motp", "threshold", "recall", "precision", "id_switches", "tp", "fp",
              "fn", "frames")


def paper_metric(inputs: MetricInputs) -> dict[str, Any]:
    """The paper's MOTA and MOTP at the run's threshold, with the counts behind them (SPEC §2.4)."""
    best = dict(inputs.operating_point)
    return {
        "n_gt": inputs.all_records.n_gt,
        "n_vehicles": int(sum(len({int(i) for f in m for i in f.gt_track_id}) for m in inputs.matches)),
        **best,
        "frames": int(sum(s.end_frame - s.first_frame for s in inputs.scenes)),
    }


def clear_metric(inputs: MetricInputs) -> dict[str, Any]:
    """Standard CLEAR MOT beside the paper's (last-matched ID switches at the same threshold)."""
    clear = combine_clear(inputs.clear_parts)
    return {"clear_mota": 100.0 * float(clear["MOTA"]), "clear_motp": 100.0 * float(clear["MOTP"]),
            "clear_id_switches": int(clear["IDSW"])}


def hota_metric(inputs: MetricInputs) -> dict[str, Any]:
    """HOTA with its detection and association parts."""
    hota = combine_hota(inputs.hota_parts)
    return {"hota": 100.0 * float(hota["HOTA"]), "deta": 100.0 * float(hota["DetA"]),
            "assa": 100.0 * float(hota["AssA"])}


def identity_metric(inputs: MetricInputs) -> dict[str, Any]:
    """IDF1."""
    ident = combine_identity([identity_metrics(s, inputs.params.iou_threshold) for s in inputs.standard])
    return {"idf1": 100.0 * float(ident["IDF1"])}


def units_metric(inputs: MetricInputs) -> dict[str, Any]:
    """The per-scene results and the per-scene and per-block sums behind MOTA and HOTA (bootstrap intervals).

    See :mod:`framework.evaluation.scene_results` and :mod:`framework.evaluation.units`.

    ``best_operating_point`` reports nothing (tp = fp = 0) when no threshold gives a positive MOTA: then
    nothing is kept. A fixed threshold keeps what it keeps, even nothing.
    """
    best = inputs.operating_point
    kept = best["threshold"] if best["tp"] + best["fp"] > 0 else float("inf")
    if inputs.fixed_threshold is not None:
        kept = float(inputs.fixed_threshold)
    units = unit_counts(inputs.scenes, inputs.matches, inputs.records, inputs.standard, inputs.hota_parts, kept)
    return {"per_scene": scene_results(inputs, kept), **units}


def prediction_metric(inputs: MetricInputs) -> dict[str, Any]:
    """How many ground truths the 1-second-ahead predictions face and the best recall they reach (panel 4)."""
    if inputs.prediction_records is None or inputs.prediction_curves is None:
        return {}
    recall = inputs.prediction_curves.recall
    return {"prediction_n_gt": inputs.prediction_records.n_gt,
            "prediction_max_recall": float(recall.max()) if len(recall) else 0.0}


#: The framework's metrics, in the order they are computed; plugins add theirs with ``persistbench_metrics``.
FRAMEWORK_METRICS = [
    MetricSpec("paper", paper_metric, PAPER_KEYS, "the paper's MOTA/MOTP at the best threshold of the sweep"),
    MetricSpec("clear", clear_metric, ("clear_mota", "clear_motp", "clear_id_switches"), "standard CLEAR MOT"),
    MetricSpec("hota", hota_metric, ("hota", "deta", "assa"), "HOTA, DetA, AssA"),
    MetricSpec("identity", identity_metric, ("idf1",), "IDF1"),
    MetricSpec("units", units_metric, ("per_scene", "per_scene_sums", "per_block"),
               "per-scene results; per-scene and per-block sums (bootstrap)"),
    MetricSpec("prediction", prediction_metric, ("prediction_n_gt", "prediction_max_recall"),
               "prediction ground truths and best recall"),
]


def metric_registry(pm: Any = None) -> dict[str, MetricSpec]:
    """The framework's metrics, then every plugin's (``persistbench_metrics`` of ``pm``), by name.

    A name or a key provided twice fails naming both providers, so a plugin cannot silently replace a
    framework number. ``pm=None``: the framework's metrics alone.
    """
    table: dict[str, MetricSpec] = {}
    origin: dict[str, str] = {}
    key_owner: dict[str, str] = {}
    provided = [("framework", FRAMEWORK_METRICS)]
    if pm is not None:
        provided += [(impl.plugin_name, impl.function() or []) for impl in pm.hook.persistbench_metrics.get_hookimpls()]
    for plugin, specs in provided:
        for spec in specs:
            if not isinstance(spec, MetricSpec):
                raise PluginError("metric", plugin, f"persistbench_metrics returned {type(spec).__name__}; "
                                                    "expected MetricSpec")
            if spec.name in table:
                raise ConfigError(f"metric {spec.name!r} is provided by both {origin[spec.name]!r} and {plugin!r}")
            for key in spec.keys:
                if key in key_owner:
                    raise ConfigError(f"metric {spec.name!r} ({plugin!r}) declares key {key!r}, already "
                                      f"written by metric {key_owner[key]!r}")
                key_owner[key] = spec.name
            table[spec.name] = spec
            origin[spec.name] = plugin
    return table


@lru_cache(maxsize=1)
def installed_metrics() -> tuple[MetricSpec, ...]:
    """The metrics of this installation (framework and entry-point plugins), found once per process.

    Why cached: tuning re-scores a run at hundreds of thresholds and discovery reads every entry point.
    """
    from framework.plugins import make_plugin_manager

    return tuple(metric_registry(make_plugin_manager()).values())


def select_metrics(names: Iterable[str], table: Mapping[str, MetricSpec]) -> list[MetricSpec]:
    """The metrics ``names`` of ``table``, in that order; an unknown name fails listing the available ones."""
    unknown = [n for n in names if n not in table]
    if unknown:
        raise ConfigError(f"unknown metric {unknown[0]!r}; available metrics: {', '.join(table)}")
    return [table[n] for n in names]


def compute_metrics(metrics: Iterable[MetricSpec], inputs: MetricInputs) -> dict[str, Any]:
    """Every metric's keys, in order; a metric that fails or writes an undeclared key raises naming it."""
    out: dict[str, Any] = {}
    for spec in metrics:
        try:
            values = spec.compute(inputs)
        except Exception as error:
            raise PluginError("metric", spec.name, f"failed: {type(error).__name__}: {error}") from error
        if not isinstance(values, Mapping):
            raise PluginError("metric", spec.name, f"returned {type(values).__name__}; expected a mapping of its keys")
        undeclared = sorted(set(values) - set(spec.keys))
        if undeclared:
            raise PluginError("metric", spec.name, f"returned undeclared key(s) {undeclared}; declared: "
                                                   f"{list(spec.keys)}")
        out.update(values)
    return out


__all__ = ["FRAMEWORK_METRICS", "PAPER_KEYS", "compute_metrics", "installed_metrics", "metric_registry",
           "select_metrics"]
