"""The plugin contract: built-ins found, third-party plugins registered through the same hook."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from framework.api import Boxes, Detections, Detector, DetectorSpec, FrameInputs, hookimpl
from framework.errors import ConfigError
from framework.evaluation.prepare import EvalParams
from framework.kitti.layout import default_root
from framework.plugins import build_registry, builtin_plugin_modules, make_plugin_manager, plugin_modules
from framework.runner import RunSettings, needs_lidar, run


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
    builtins = {name for name, _ in builtin_plugin_modules()}
    plugin_origins = {o for (kind, _), o in registry.origin.items() if kind != "mode"}
    assert plugin_origins == builtins - {"framework"}  # every plugin module provides one (framework: modes only)
    for (kind, name), origin in registry.origin.items():
        assert registry.get(kind, name).name == name and origin in builtins | {"framework"}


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


def test_builtins_are_exactly_the_modules_of_the_pyproject_plugin_packages() -> None:
    """One list: the entry points name the plugin packages; every module of them with hooks is a built-in."""
    import tomllib

    declared = tomllib.loads((Path(__file__).resolve().parents[2] / "pyproject.toml").read_text())
    declared = declared["project"]["entry-points"]["persistbench"]
    assert declared == {"framework": "framework.modes", "detectors": "plugins.detectors",
                        "trackers": "plugins.trackers"}
    pm = make_plugin_manager(autoload=False)
    registered = {name: plugin.__name__ for name, plugin in pm.list_name_plugin()}
    assert registered == {
        "framework": "framework.modes",
        "fusion": "plugins.detectors.fusion", "mono3d": "plugins.detectors.mono3d.plugin",
        "monogrnet": "plugins.detectors.monogrnet", "pointrcnn": "plugins.detectors.pointrcnn",
        "sparse_lidar": "plugins.detectors.sparse_lidar.plugin", "voxeljones": "plugins.detectors.voxeljones.plugin",
        "ab3dmot": "plugins.trackers.ab3dmot", "no_tracking": "plugins.trackers.no_tracking",
        "pdfmht": "plugins.trackers.pdfmht.plugin"}


#: A complete detector plugin in one file: what a new built-in in ``plugins/detectors/`` looks like.
ONE_FILE_DETECTOR = """
from dataclasses import dataclass

import numpy as np

from framework.api import Boxes, Detections, Detector, DetectorSpec, FrameInputs, hookimpl, param


@dataclass
class AheadParams:
    distance: float = param(12.0, gt=0)  #: metres ahead of the ego car


class Ahead(Detector):
    provenance = "one box straight ahead [STAND-IN]"
    is_stand_in = True

    def __init__(self, params: AheadParams) -> None:
        self.params = params

    def detect(self, inputs: FrameInputs) -> Detections:
        boxes = Boxes(np.array([[self.params.distance, 0.0, 0.0, 2.0, 0.9]]), np.array([0.0]), np.array([0.75]))
        return Detections(inputs.frame, boxes, np.array([5.0]), np.array([0.9]), np.eye(5)[None], "ahead")


@hookimpl
def persistbench_detectors():
    return [DetectorSpec(name="ahead", factory=Ahead, params=AheadParams, summary="one box ahead")]
"""


def test_a_new_module_in_a_plugin_package_is_a_plugin_with_no_registration(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Adding a detector is one file: a module dropped into a plugin package is found, and passes the suite."""
    import importlib

    from framework.testing import check_detector

    package = tmp_path / "demo_plugins"
    (package / "helpers").mkdir(parents=True)
    (package / "__init__.py").write_text('"""A plugin package: no hooks here."""\n')
    (package / "ahead.py").write_text(ONE_FILE_DETECTOR)
    (package / "no_hooks.py").write_text("X = 1\n")  # a helper module: not a plugin
    (package / "helpers" / "__init__.py").write_text("")  # a subpackage without plugin.py: not a plugin
    monkeypatch.syspath_prepend(str(tmp_path))
    found = plugin_modules("demo", importlib.import_module("demo_plugins"))
    assert [name for name, _ in found] == ["ahead"]
    registry = build_registry(make_plugin_manager(autoload=False, extra=[found[0][1]]))
    spec = registry.get("detector", "ahead")
    check_detector(spec, {"distance": 10.0})


def test_a_plugin_module_named_by_an_entry_point_is_registered_as_itself() -> None:
    import plugins.detectors.pointrcnn as module

    assert plugin_modules("mine", module) == [("mine", module)]


def test_a_checkout_that_is_not_installed_fails_in_one_line(monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib.metadata

    monkeypatch.setattr(importlib.metadata, "entry_points", lambda **kwargs: [])
    with pytest.raises(ConfigError, match=r"not installed.*pip install -e \."):
        make_plugin_manager(autoload=False)


def test_blocked_builtin_is_gone(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PERSISTBENCH_DISABLED_PLUGINS", "monogrnet, fusion")
    registry = build_registry(make_plugin_manager(autoload=False))
    assert "monogrnet" not in registry.detectors and "fusion" not in registry.detectors
    assert "pointrcnn" in registry.detectors


def test_modes_come_from_the_framework_table_and_plugins() -> None:
    from framework.api import ModeSpec
    from framework.modes import FRAMEWORK_MODES

    class ModePlugin:
        @hookimpl
        def persistbench_modes(self) -> list[ModeSpec]:
            return [ModeSpec("hello", lambda cfg, context: 3, "says hello")]

    registry = build_registry(make_plugin_manager(autoload=False, extra=[ModePlugin()]))
    assert {spec.name for spec in FRAMEWORK_MODES} <= set(registry.modes)
    for name in ("detector_check", "detector_table", "train_detector"):
        assert registry.origin[("mode", name)] == "voxeljones"
    assert registry.origin[("mode", "run")] == "framework"
    assert registry.get("mode", "hello").run(None, None) == 3
    with pytest.raises(ConfigError, match="unknown mode 'x'; available modes: check, detector_check, "):
        registry.get("mode", "x")


def test_a_plugin_mode_may_not_shadow_a_framework_mode() -> None:
    from framework.api import ModeSpec

    class Shadow:
        @hookimpl
        def persistbench_modes(self) -> list[ModeSpec]:
            return [ModeSpec("run", lambda cfg, context: None)]

    with pytest.raises(ConfigError, match="mode 'run' is provided by both 'framework' and"):
        build_registry(make_plugin_manager(autoload=False, extra=[Shadow()]))


def test_api_module_needs_no_discovery_module() -> None:
    """framework.api is the contract; framework.plugins (discovery) imports it, never the reverse."""
    import ast

    tree = ast.parse((Path(__file__).resolve().parents[2] / "framework" / "api.py").read_text())
    imported = {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    assert "framework.plugins" not in imported and "framework.hookspecs" not in imported
