"""The layering rule of the code base, checked on the source text (DESIGN §3.2, issue 16).

Why: ``framework/`` is what every plugin builds on (types, geometry such as the tile grid, lidar,
evaluation, the runner); plugins are interchangeable parts that plug into it. If framework code
imported a plugin, removing or replacing that plugin would break the framework, and a third-party
plugin could never stand beside the built-ins as an equal. For the same reason detectors and trackers
do not import each other: anything both need (the tile grid, ground planes, lidar visibility) is
framework code. No framework module names a plugin module: the plugin discovery of
:mod:`framework.plugins` finds the built-ins through the entry points of our ``pyproject.toml``.

The check parses every module with :mod:`ast`, so it sees lazy imports inside functions and
``if TYPE_CHECKING:`` imports too, and it needs nothing imported.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
#: Framework modules allowed to name plugin modules (none: discovery goes through entry points).
ALLOWED_FRAMEWORK_TO_PLUGINS: set[str] = set()


def imported_modules(path: Path, source: str | None = None) -> list[tuple[int, str]]:
    """``(line, module)`` of every ``import`` / ``from ... import`` statement of ``path``, at any depth.

    ``from a.b import c`` yields ``a.b`` and ``a.b.c`` (``c`` may be a submodule); relative imports are
    resolved against the module's package, so ``from ..trackers import x`` inside ``plugins/detectors``
    is caught too. ``source`` replaces the file's text (the checker's own tests).
    """
    text = path.read_text(encoding="utf-8") if source is None else source
    tree = ast.parse(text, filename=str(path))
    package = list(path.relative_to(REPO).parts[:-1])  # the package a relative import starts from
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            out.append((node.lineno, module))
            out += [(node.lineno, f"{module}.{alias.name}") for alias in node.names if alias.name != "*"]
    return out


def _violations(folder: str, forbidden: str, allowed: set[str] = frozenset()) -> list[str]:
    found = []
    for path in sorted((REPO / folder).rglob("*.py")):
        rel = path.relative_to(REPO).as_posix()
        if rel in allowed:
            continue
        lines = sorted({line for line, module in imported_modules(path)
                        if module == forbidden or module.startswith(forbidden + ".")})
        found += [f"{rel}:{line}" for line in lines]
    return found


def test_framework_does_not_import_plugins() -> None:
    bad = _violations("framework", "plugins", ALLOWED_FRAMEWORK_TO_PLUGINS)
    assert not bad, f"framework modules import plugins (move the shared part into framework): {bad}"


def test_detectors_do_not_import_trackers() -> None:
    bad = _violations("plugins/detectors", "plugins.trackers")
    assert not bad, f"detector plugins import tracker plugins: {bad}"


def test_trackers_do_not_import_detectors() -> None:
    bad = _violations("plugins/trackers", "plugins.detectors")
    assert not bad, f"tracker plugins import detector plugins: {bad}"


def test_discovery_names_plugins_by_string_only() -> None:
    """framework/plugins.py loads plugins through entry points; it has no import statement of them."""
    assert not [m for _, m in imported_modules(REPO / "framework/plugins.py") if m.split(".")[0] == "plugins"]


@pytest.mark.parametrize("source, expected", [
    ("import plugins.trackers.pdfmht.grid\n", "plugins.trackers.pdfmht.grid"),
    ("from plugins.trackers import pdfmht\n", "plugins.trackers.pdfmht"),
    ("def f():\n    from plugins.detectors.voxeljones.check import x\n", "plugins.detectors.voxeljones.check"),
    ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import plugins\n", "plugins"),
])
def test_checker_sees_every_form_of_import(source: str, expected: str) -> None:
    """The checker itself: top-level, lazy and TYPE_CHECKING imports are all reported."""
    assert expected in [m for _, m in imported_modules(REPO / "framework" / "probe.py", source)]


def test_checker_resolves_relative_imports() -> None:
    source = "from ..trackers.pdfmht import grid\n"
    assert "plugins.trackers.pdfmht" in [m for _, m in imported_modules(REPO / "plugins/detectors/probe.py", source)]
