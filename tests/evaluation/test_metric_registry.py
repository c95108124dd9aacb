"""The metric registry: the framework's metrics in a table, a plugin's added through ``persistbench_metrics``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from evaluation_cases import CALIB, car, ground_truth, table

from framework.api import MetricInputs, MetricSpec, hookimpl
from framework.errors import ConfigError, PluginError
from framework.evaluation.evaluate import SceneData, evaluate_scenes
from framework.evaluation.metrics.registry import (
    FRAMEWORK_METRICS,
    installed_metrics,
    metric_registry,
    select_metrics,
)
from framework.evaluation.prepare import EvalParams
from framework.plugins import build_registry, make_plugin_manager

LABELS = {f: ground_truth(f, [10, 11], [car(15, 2), car(20, -3)]) for f in range(3)}
ESTIMATES = table([(0, 1, car(15.1, 2.0), 0.9), (0, 2, car(20.0, -3.1), 0.8), (1, 1, car(15.0, 2.1), 0.9),
                   (2, 1, car(15.0, 2.0), 0.9)])
SCENES = [SceneData(0, 0, 3, LABELS, CALIB, ESTIMATES, predictions=ESTIMATES)]


def kept_estimates(inputs: MetricInputs) -> dict[str, Any]:
    return {"kept_estimates": int(sum(len(ids) for s in inputs.standard for ids in s.tracker_ids))}


class CountingPlugin:
    """A third-party metric: how many estimates the run's threshold keeps."""

    @hookimpl
    def persistbench_metrics(self) -> list[MetricSpec]:
        return [MetricSpec("kept", kept_estimates, ("kept_estimates",), "estimates kept at the threshold")]


def test_the_registry_lists_the_framework_metrics_in_order() -> None:
    assert list(metric_registry()) == ["paper", "clear", "hota", "identity", "units", "prediction"]
    assert [m.name for m in installed_metrics()][:6] == list(metric_registry())


def test_every_key_of_the_evaluation_is_declared_by_exactly_one_metric() -> None:
    metrics, _, _ = evaluate_scenes(SCENES, EvalParams(), metrics=FRAMEWORK_METRICS)
    declared = [key for spec in FRAMEWORK_METRICS for key in spec.keys]
    assert len(declared) == len(set(declared))
    assert set(metrics) == set(declared)
    fixed, _, _ = evaluate_scenes(SCENES, EvalParams(), threshold=0.85, metrics=FRAMEWORK_METRICS)
    assert set(fixed) == set(declared) | {"threshold_policy"}


def test_a_metric_added_through_the_hook_is_computed_beside_the_framework_ones() -> None:
    table_ = metric_registry(make_plugin_manager(autoload=False, extra=[CountingPlugin()]))
    assert list(table_)[-1] == "kept"
    metrics, _, _ = evaluate_scenes(SCENES, EvalParams(), metrics=list(table_.values()))
    assert metrics["kept_estimates"] == metrics["tp"] + metrics["fp"] == 4
    alone, _, _ = evaluate_scenes(SCENES, EvalParams(), metrics=FRAMEWORK_METRICS)
    assert {k: v for k, v in metrics.items() if k != "kept_estimates"} == alone


def test_a_metric_added_through_the_hook_appears_in_metrics_json(tmp_path: Path, plugin_values: Any) -> None:
    from framework.kitti.layout import default_root
    from framework.runner import RunSettings, execute, plan_run

    pm = make_plugin_manager(autoload=False, extra=[CountingPlugin()])
    detector = {**plugin_values("detector", "pointrcnn"), "name": "pointrcnn"}
    settings = RunSettings(detector=detector, tracker={"name": "none"}, dataset_root=default_root(),
                           scenes=["0:0-10"], eval=EvalParams(), output_dir=tmp_path, progress=False)
    execute(plan_run(settings, build_registry(pm), metrics=metric_registry(pm).values()))
    written = json.loads((tmp_path / "metrics.json").read_text())
    assert written["kept_estimates"] == written["tp"] + written["fp"]  # the same threshold as the paper's MOTA
    assert "hota" in written and "per_scene" in written


def test_an_unknown_metric_fails_naming_it_and_the_available_ones() -> None:
    with pytest.raises(ConfigError, match=r"unknown metric 'mostly_ok'; available metrics: paper, clear"):
        select_metrics(["paper", "mostly_ok"], metric_registry())
    assert [m.name for m in select_metrics(["hota", "paper"], metric_registry())] == ["hota", "paper"]


def test_a_failing_metric_fails_naming_it() -> None:
    def broken(inputs: MetricInputs) -> dict[str, Any]:
        raise ZeroDivisionError("no frames")

    with pytest.raises(PluginError, match=r"^metric 'broken': failed: ZeroDivisionError: no frames$"):
        evaluate_scenes(SCENES, EvalParams(), metrics=[*FRAMEWORK_METRICS, MetricSpec("broken", broken, ("x",))])


def test_a_metric_writing_an_undeclared_key_fails_naming_it() -> None:
    sneaky = MetricSpec("sneaky", lambda inputs: {"mota": 100.0}, ("sneaky_value",))
    with pytest.raises(PluginError, match=r"^metric 'sneaky': returned undeclared key\(s\) \['mota'\]"):
        evaluate_scenes(SCENES, EvalParams(), metrics=[*FRAMEWORK_METRICS, sneaky])


def test_a_plugin_may_not_reuse_a_framework_metric_name_or_key() -> None:
    class SameName:
        @hookimpl
        def persistbench_metrics(self) -> list[MetricSpec]:
            return [MetricSpec("hota", kept_estimates, ("kept_estimates",))]

    class SameKey:
        @hookimpl
        def persistbench_metrics(self) -> list[MetricSpec]:
            return [MetricSpec("my_mota", kept_estimates, ("mota",))]

    with pytest.raises(ConfigError, match=r"metric 'hota' is provided by both 'framework' and"):
        metric_registry(make_plugin_manager(autoload=False, extra=[SameName()]))
    with pytest.raises(ConfigError, match=r"metric 'my_mota' .* declares key 'mota', already written by metric "
                                          r"'paper'"):
        metric_registry(make_plugin_manager(autoload=False, extra=[SameKey()]))
