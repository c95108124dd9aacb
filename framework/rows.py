"""The paper table's rows: ``conf/row/<name>.yaml`` read as plain configs (what they set, what they are).

A row is a config file like any other (``+row=<name>``): it chooses a detector and a tracker and sets
values, and nothing else says them again. Its run directory and variant are those of the composed
config (:func:`framework.config.variant_name`), so a row run and the equivalent command line share one
directory and one cache entry; :func:`row_variant` finds that variant without composing, from the
file's values over the plugins' defaults (:func:`framework.config.baseline`).
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path
from typing import Any

import yaml

from framework.errors import ConfigError

#: The paper rows, one YAML each (``+row=<name>``).
CONF_ROW = Path(__file__).resolve().parents[1] / "conf" / "row"

#: Top-level keys of a row file that are not settings of the run.
_NOT_SETTINGS = ("defaults", "row")


@dataclasses.dataclass(frozen=True)
class RowConfig:
    """What a ``conf/row/<name>.yaml`` says (read as YAML, without composing)."""

    name: str
    detector: str
    tracker: str
    settings: dict[str, Any]  #: the values the row sets, nested as in the file (``{"tracker": {"genuity": False}}``)
    paper_row: str
    data: str
    base: str = ""  #: a cutoff row: the row it applies the cutoff to
    cutoff: float | None = None  #: a cutoff row: its cutoff

    @property
    def block(self) -> str:
        return self.name.split("-", 1)[0]

    @property
    def genuity_off(self) -> bool:
        return (self.settings.get("tracker") or {}).get("genuity") is False

    @property
    def overrides(self) -> tuple[str, ...]:
        """The row's settings as command-line overrides (``tracker.genuity=false``; the equivalent command line)."""
        from framework.config import overrides_of

        return tuple(overrides_of(self.settings, _baseline(self)))


def _baseline(row: RowConfig, registry: Any = None) -> dict:
    from framework.config import baseline

    return baseline(registry or default_registry(), row.detector, row.tracker)


def read_row(path: Path) -> RowConfig:
    """A row config file: its detector and tracker (``override /detector: X``), its settings and names."""
    text = yaml.safe_load(Path(path).read_text()) or {}
    chosen = {"detector": "pointrcnn", "tracker": "pdfmht"}  # conf/config.yaml's defaults
    for item in text.get("defaults", []) or []:
        if isinstance(item, dict):
            for key, value in item.items():
                kind = str(key).removeprefix("override ").strip().lstrip("/")
                if kind in chosen:
                    chosen[kind] = str(value)
    row = text.get("row", {}) or {}
    cutoff = row.get("cutoff") or {}
    return RowConfig(name=str(row.get("name", Path(path).stem)), detector=chosen["detector"],
                     tracker=chosen["tracker"], settings={k: v for k, v in text.items() if k not in _NOT_SETTINGS},
                     paper_row=str(row.get("paper_row", "")), data=str(row.get("data", "")),
                     base=str(row.get("base", "") or ""),
                     cutoff=float(cutoff["value"]) if isinstance(cutoff, dict) and "value" in cutoff else None)


def row_configs(row_dir: Path = CONF_ROW) -> list[RowConfig]:
    """Every row config, sorted by name."""
    return [read_row(p) for p in sorted(Path(row_dir).glob("*.yaml"))]


def block_rows(block: str, row_dir: Path = CONF_ROW) -> list[RowConfig]:
    """The rows of ``block`` a cutoff is tuned for and applied to: ``<block>-*``, not the cutoff rows."""
    rows = [r for r in row_configs(row_dir) if r.name.startswith(f"{block}-") and not r.base]
    if not rows:
        blocks = sorted({r.block for r in row_configs(row_dir) if not r.base and r.block != "realsim"})
        raise ConfigError(f"tune.block={block!r}: no rows conf/row/{block}-*.yaml; blocks: {', '.join(blocks)}")
    return rows


@functools.cache
def default_registry():
    """The plugins, built once (every row's defaults come from them)."""
    from framework.plugins import build_registry

    return build_registry()


def row_variant(row: RowConfig, registry: Any = None) -> str:
    """The run-directory variant of a row on the paper's scenes (:func:`framework.config.variant_name` of its
    settings over the defaults, as the composed ``+row=<name>`` config gives it)."""
    from framework.config import merge_values, variant_name

    base = _baseline(row, registry)
    return variant_name(merge_values(base, row.settings), base)
