"""The example plugin package (``examples/persistbench-example-plugins``) honours the plugin contract.

Why in the main suite, without installing anything: the example is what a plugin author copies, and
``docs/writing_plugins.md`` shows its code; if the API changed under it, the example would rot
silently. Its modules are imported from ``examples/…/src`` (``sys.path``), checked with the contract
suite (:mod:`framework.testing`), expanded as a plugin package the way an installed entry point is,
and compared with the code the guide shows.
"""

from __future__ import annotations

import importlib
import re
import tomllib
from pathlib import Path
from types import ModuleType

import pytest

from framework.plugins import plugin_modules
from framework.testing import check_detector, check_tracker

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "examples" / "persistbench-example-plugins"
GUIDE = REPO / "docs" / "writing_plugins.md"


@pytest.fixture
def example(monkeypatch: pytest.MonkeyPatch) -> ModuleType:
    """The example's plugin package, imported from its source folder (an installed copy is the same code)."""
    monkeypatch.syspath_prepend(str(EXAMPLE / "src"))
    return importlib.import_module("persistbench_example")


def test_the_example_tracker_honours_the_contract(example: ModuleType) -> None:
    nearest = importlib.import_module("persistbench_example.nearest")
    (spec,) = nearest.persistbench_trackers()
    assert spec.name == "nearest"
    check_tracker(spec, frames=6)


def test_the_example_detector_honours_the_contract(example: ModuleType) -> None:
    csv_cars = importlib.import_module("persistbench_example.csv_cars")
    (spec,) = csv_cars.persistbench_detectors()
    assert spec.name == "csv_cars"
    check_detector(spec, frames=3)


def test_the_entry_point_names_a_plugin_package_of_both_plugins(example: ModuleType) -> None:
    """What ``pip install`` registers: the pyproject's one entry point, expanded into its two plugin modules."""
    entry_points = tomllib.loads((EXAMPLE / "pyproject.toml").read_text())["project"]["entry-points"]["persistbench"]
    assert entry_points == {"example": "persistbench_example"}
    found = plugin_modules("example", importlib.import_module(entry_points["example"]))
    assert [(name, module.__name__) for name, module in found] == [
        ("csv_cars", "persistbench_example.csv_cars"), ("nearest", "persistbench_example.nearest")]


@pytest.mark.parametrize("module", ["nearest", "csv_cars"])
def test_the_guide_shows_the_example_code(module: str) -> None:
    """Each example module appears in the guide in full, in a block headed by its path."""
    path = f"examples/persistbench-example-plugins/src/persistbench_example/{module}.py"
    blocks = re.findall(r"```python\n(.*?)```", GUIDE.read_text(), flags=re.DOTALL)
    shown = [block for block in blocks if block.startswith(f"# {path}\n")]
    assert len(shown) == 1, f"the guide has {len(shown)} blocks headed '# {path}'"
    assert shown[0].removeprefix(f"# {path}\n") == (REPO / path).read_text()


def test_the_guide_names_the_entry_point_and_the_ci_runs_the_example() -> None:
    guide = GUIDE.read_text()
    assert 'example = "persistbench_example"' in guide
    ci = (REPO / ".ci" / "run").read_text()
    assert "pip install -q ./examples/persistbench-example-plugins" in ci
    assert "python run.py tracker=nearest +experiment=smoke results_dir=results/ci-example progress=false" in ci
