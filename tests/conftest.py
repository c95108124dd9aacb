"""Fixtures shared by every test: the plugin registry and each plugin's values for the contract suite.

Why here: :mod:`tests.test_plugin_contracts` runs :mod:`framework.testing` over *every* registered
plugin, so a new built-in is checked without editing a name list. ``pytest_generate_tests``
parametrizes any test asking for ``detector_name`` or ``tracker_name`` over the registry; the
registry is built only for such tests (importing every plugin costs a second).
"""

from __future__ import annotations

import os
from functools import cache
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import settings

CONF = Path(__file__).resolve().parents[1] / "conf"

# Property-based tests draw the same examples on every run (a test suite is a measurement too: the same
# command gives the same result, and a failure seen once can be reproduced). HYPOTHESIS_PROFILE=explore draws
# fresh examples, to hunt for new failures on purpose.
settings.register_profile("reproducible", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "reproducible"))


@cache
def plugin_registry() -> Any:
    """The built-in plugins, without third-party entry points (the tests check what this checkout ships)."""
    from framework.plugins import build_registry, make_plugin_manager

    return build_registry(make_plugin_manager(autoload=False))


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    for kind in ("detector", "tracker"):
        if f"{kind}_name" in metafunc.fixturenames:
            table = plugin_registry().detectors if kind == "detector" else plugin_registry().trackers
            metafunc.parametrize(f"{kind}_name", sorted(table))


@pytest.fixture(scope="session")
def registry() -> Any:
    """The registry of built-in plugins (see :func:`plugin_registry`)."""
    return plugin_registry()


def _monogrnet_outputs(folder: Path, frames: range) -> Path:
    """MonoGRNet-style KITTI-object files of sequence 0000 made from its labels (no MonoGRNet output is embedded)."""
    from framework.kitti.layout import default_root

    rows: dict[int, list[str]] = {f: [] for f in frames}
    for line in (default_root() / "training" / "label_02" / "0000.txt").read_text().splitlines():
        cells = line.split()
        if len(cells) > 2 and int(cells[0]) in rows and cells[2] != "DontCare":
            rows[int(cells[0])].append(" ".join([*cells[2:], "0.8"]))
    for frame, lines in rows.items():
        path = folder / "0000" / f"{frame:06d}.txt"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("\n".join(lines) + "\n")
    return folder


@pytest.fixture
def plugin_values(tmp_path: Path) -> Any:
    """``values(kind, name)``: the config values a run would give the plugin, on the embedded data.

    They are the option YAML's keys (``conf/<kind>/<name>.yaml``, ``${dataset.root}`` resolved to the
    embedded tree) over the schema defaults; MonoGRNet, whose outputs are not embedded, reads files
    made from the labels.
    """
    from framework.kitti.layout import default_root

    def resolve(value: Any) -> Any:
        if isinstance(value, str):
            return value.replace("${dataset.root}", str(default_root()))
        if isinstance(value, dict):
            return {k: resolve(v) for k, v in value.items()}
        if isinstance(value, list):
            return [resolve(v) for v in value]
        return value

    def values(kind: str, name: str) -> dict[str, Any]:
        path = CONF / kind / f"{name}.yaml"
        data = yaml.safe_load(path.read_text()) if path.is_file() else {}
        out = {k: resolve(v) for k, v in (data or {}).items() if k not in ("defaults", "name")}
        if kind == "detector" and name == "monogrnet":
            out["path"] = str(_monogrnet_outputs(tmp_path / "monogrnet", range(0, 10)))
        return out

    return values
