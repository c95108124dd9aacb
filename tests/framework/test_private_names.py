"""No module of the project uses another module's private (underscore) names (issue 16).

Why: a leading underscore says "only this module relies on this"; its owner may rename or change it
without looking elsewhere. A module that imports ``_helper`` from another, or calls ``other._helper``,
makes that promise false and ties the two modules together invisibly. What two modules share is public
(no underscore) and documented. The check parses every module under ``framework/`` and ``plugins/`` with
:mod:`ast`, so it sees imports at any depth and needs nothing imported; it finds

* ``from <project module> import _name`` (a private function, class or submodule), and
* ``<module>._name`` where ``<module>`` was bound by an import of a project module.

Dunder names (``__version__``) are public by convention and allowed.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PROJECT = ("framework", "plugins")


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _absolute(path: Path, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    package = list(path.relative_to(REPO).parts[:-1]) if path.is_absolute() else list(path.parts[:-1])
    base = package[: len(package) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def private_uses(path: Path, source: str | None = None) -> list[str]:
    """``"<path>:<line>: <what>"`` for every use of another project module's private name in ``path``."""
    text = path.read_text(encoding="utf-8") if source is None else source
    tree = ast.parse(text, filename=str(path))
    name = path.relative_to(REPO) if path.is_absolute() else path
    modules: set[str] = set()  # local names bound to project modules
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            module = _absolute(path, node)
            if module.split(".")[0] not in PROJECT:
                continue
            for alias in node.names:
                if _private(alias.name):
                    found.append(f"{name}:{node.lineno}: imports {alias.name} from {module}")
                else:
                    modules.add(alias.asname or alias.name)  # may be a submodule: checked as one below
        elif isinstance(node, ast.Import):
            for alias in node.names:
                parts = alias.name.split(".")
                if parts[0] in PROJECT:
                    private = [p for p in parts if _private(p)]
                    if private:
                        found.append(f"{name}:{node.lineno}: imports private module {alias.name}")
                    modules.add(alias.asname or parts[0])
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and _private(node.attr) and isinstance(node.value, ast.Name)
                and node.value.id in modules):
            found.append(f"{name}:{node.lineno}: uses {node.value.id}.{node.attr}")
    return sorted(set(found))


def _sources() -> list[Path]:
    return sorted(p for folder in PROJECT for p in REPO.joinpath(folder).rglob("*.py"))


@pytest.mark.parametrize("path", _sources(), ids=lambda p: str(p.relative_to(REPO)))
def test_no_module_uses_another_modules_private_names(path: Path) -> None:
    assert private_uses(path) == []


def test_the_check_finds_private_imports_and_attributes_and_allows_public_ones() -> None:
    source = ("from framework.runner import _batches, run\n"
              "from plugins.trackers.pdfmht import mht\n"
              "import framework.evaluation.prepare as prep\n"
              "from numpy import _private_numpy\n"
              "x = mht._children(1) + prep._empty_gt(0) + mht.MurtyMHT + run.__doc__\n")
    found = private_uses(Path("plugins/m.py"), source)
    assert [f.split(": ", 1)[1] for f in found] == [
        "imports _batches from framework.runner", "uses mht._children", "uses prep._empty_gt"]


def test_the_check_resolves_relative_imports() -> None:
    found = private_uses(Path("plugins/trackers/pdfmht/m.py"), "from .tracker import _stack\n")
    assert found == ["plugins/trackers/pdfmht/m.py:1: imports _stack from plugins.trackers.pdfmht.tracker"]
