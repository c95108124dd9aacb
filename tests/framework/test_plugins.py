"""The plugin contract: built-ins found, third-party plugins registered through the same hook."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from framework.errors import ConfigError
from framework.evaluation.prepare import EvalParams
from framework.hookspecs import hookimpl
from framework.interfaces import Detector
from framework.kitti.layout import default_root
from framework.plugins import BUILTIN_PLUGINS, DetectorSpec, build_registry, make_plugin_manager
from framework.runner import RunSettings, needs_lidar, run
from framework.types import Boxes, Detections, FrameInputs


@dataclass
class DummyParams:
    x: float = 12.0


class DummyDetector(Detector):
    """One fixed box straight ahead in every frame."""

    provenance = "dummy test detector [STAND-IN]"
    is_stand_in = True

    def __init__(self, params: DummyParams) -> None:
        self.params = params

    def detect(self, inputs: FrameInputs) -> Detections:
        return Detections(inputs.frame, Boxes(np.array([[self.params.x, 0.0, 0.0, 2.0, 0.9]]), np.array([0.0]),
                                              np.array([0.75])),
                          np.array([5.0]), np.array([0.9]), np.eye(5)[None], "dummy")


class DummyPlugin:
    @hookimpl
    def persistbench_detectors(self) -> list[DetectorSpec]:
        return [DetectorSpec(name="dummy", factory=DummyDetector, params=DummyParams, summary="test")]


def test_registry_lists_builtin_detectors_and_trackers() -> None:
    """Every built-in module provides at least one plugin, recorded as its origin (no name list to keep up)."""
    registry = build_registry(make_plugin_manager(autoload=False))
    assert registry.detectors and registry.trackers
    assert set(registry.origin.values()) == set(BUILTIN_PLUGINS)
    for (kind, name), origin in registry.origin.items():
        assert registry.get(kind, name).name == name and origin in BUILTIN_PLUGINS


def test_unknown_plugin_name_lists_available_ones() -> None:
    registry = build_registry(make_plugin_manager(autoload=False))
    listed = ", ".join(sorted(registry.detectors))
    with pytest.raises(ConfigError, match=f"^unknown detector 'pointrcn'; available detectors: {listed}$"):
        registry.get("detector", "pointrcn")


def test_duplicate_plugin_names_fail_naming_both_plugins() -> None:
    class Again:
        @hookimpl
        def persistbench_detectors(self) -> list[DetectorSpec]:
            return [DetectorSpec(name="dummy", factory=DummyDetector, params=DummyParams)]

    pm = make_plugin_manager(autoload=False, extra=[DummyPlugin(), Again()])
    with pytest.raises(ConfigError, match="provided by both"):
        build_registry(pm)


def test_unknown_config_key_of_a_plugin_fails_in_one_line() -> None:
    registry = build_registry(make_plugin_manager(autoload=False, extra=[DummyPlugin()]))
    with pytest.raises(ConfigError, match=r"unknown config key\(s\) \['y'\]"):
        registry.get("detector", "dummy").build({"name": "dummy", "y": 1})


def test_third_party_detector_registered_through_the_hook_runs_end_to_end(tmp_path: Path) -> None:
    registry = build_registry(make_plugin_manager(autoload=False, extra=[DummyPlugin()]))
    settings = RunSettings(detector={"name": "dummy", "x": 14.0}, tracker={"name": "none"},
                           dataset_root=default_root(), scenes=["0:0-20"], eval=EvalParams(),
                           output_dir=tmp_path, progress=False)
    metrics = run(settings, registry)
    assert metrics["detector"] == "dummy"
    assert metrics["frames"] == 20
    assert "STAND-IN" in metrics["data"]["detections"]
    assert (tmp_path / "estimates" / "0000.txt").read_text().count("\n") == 20
    assert (tmp_path / "four_panel.png").stat().st_size > 0


@dataclass
class ModeParams:
    mode: str = "plain"


def test_requires_is_a_set_or_a_function_of_the_params() -> None:
    fixed = DetectorSpec(name="a", factory=DummyDetector, params=DummyParams, inputs=frozenset({"lidar"}))
    nothing = DetectorSpec(name="b", factory=DummyDetector, params=DummyParams)
    depends = DetectorSpec(name="c", factory=DummyDetector, params=ModeParams,
                           inputs=lambda p: ["lidar"] if p.mode == "lidar" else [])
    assert fixed.requires(DummyParams()) == frozenset({"lidar"})
    assert nothing.requires(DummyParams()) == frozenset()
    assert depends.requires(depends.make_params({"name": "c", "mode": "lidar"})) == frozenset({"lidar"})
    assert depends.requires(depends.make_params({})) == frozenset()


def test_pdfmht_needs_lidar_only_for_lidar_visibility() -> None:
    spec = build_registry(make_plugin_manager(autoload=False)).get("tracker", "pdfmht")
    for mode in ("constant", "tracks"):
        assert spec.requires(spec.make_params({"name": "pdfmht", "visibility": mode})) == frozenset()
    assert spec.requires(spec.make_params({"visibility": "lidar"})) == frozenset({"lidar"})


@pytest.mark.parametrize("detector, tracker, expected", [
    ({"name": "pointrcnn"}, {"name": "pdfmht"}, False),
    ({"name": "pointrcnn"}, {"name": "pdfmht", "visibility": "lidar"}, True),
    ({"name": "pointrcnn"}, {"name": "ab3dmot"}, False),
    ({"name": "voxeljones"}, {"name": "ab3dmot"}, True),
    ({"name": "voxeljones"}, None, True),
    ({"name": "pointrcnn"}, None, False),
])
def test_needs_lidar_asks_both_plugins(detector: dict, tracker: dict | None, expected: bool) -> None:
    registry = build_registry(make_plugin_manager(autoload=False))
    det_spec = registry.get("detector", detector["name"])
    if tracker is None:
        assert needs_lidar(det_spec, detector) is expected
    else:
        assert needs_lidar(det_spec, detector, registry.get("tracker", tracker["name"]), tracker) is expected
