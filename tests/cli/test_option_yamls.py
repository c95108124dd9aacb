"""Option YAMLs say only what differs from their plugin's schema (issue 16: one source of truth).

Each ``conf/detector/*.yaml`` and ``conf/tracker/*.yaml`` extends its plugin's params dataclass (stored in
Hydra's ConfigStore as ``/schema/<kind>/<name>``). A key that repeats the dataclass default is a second place
that has to change with it — and once they disagree, which one wins depends on the defaults-list order.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import yaml

from framework.plugins import build_registry

CONF = Path(__file__).resolve().parents[2] / "conf"
OPTION_YAMLS = sorted([*CONF.glob("detector/*.yaml"), *CONF.glob("tracker/*.yaml")])


def _default(field: dataclasses.Field) -> object:
    if field.default is not dataclasses.MISSING:
        return field.default
    if field.default_factory is not dataclasses.MISSING:
        return field.default_factory()
    return dataclasses.MISSING


def _repeated(data: dict, defaults: dict) -> list[str]:
    """The keys of an option YAML whose value equals the schema default."""
    return sorted(k for k, v in data.items() if k in defaults and defaults[k] == v)


def test_there_are_option_yamls() -> None:
    assert {p.stem for p in OPTION_YAMLS} >= {"pointrcnn", "mono3d", "fusion", "pdfmht", "ab3dmot", "none"}


@pytest.mark.parametrize("path", OPTION_YAMLS, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_an_option_yaml_repeats_no_default_and_names_only_schema_keys(path: Path) -> None:
    data = yaml.safe_load(path.read_text())
    spec = build_registry().get(path.parent.name, data["name"])
    defaults = {f.name: _default(f) for f in dataclasses.fields(spec.params)}
    unknown = sorted(set(data) - set(defaults) - {"name", "defaults"})
    assert not unknown, f"{path.name}: keys not in {spec.params.__name__}: {unknown}"
    repeated = _repeated(data, defaults)
    assert not repeated, f"{path.name} repeats the defaults of {spec.params.__name__}: {repeated}"
    assert data["defaults"][0] == f"/schema/{path.parent.name}/{data['name']}@_here_"


def test_the_check_catches_a_repeated_default(tmp_path: Path) -> None:
    """The check itself can fail: pointrcnn's min_probability written out at its default is refused."""
    spec = build_registry().get("detector", "pointrcnn")
    defaults = {f.name: _default(f) for f in dataclasses.fields(spec.params)}
    data = {**yaml.safe_load((CONF / "detector" / "pointrcnn.yaml").read_text()), "min_probability": 0.03}
    assert _repeated(data, defaults) == ["min_probability"]
