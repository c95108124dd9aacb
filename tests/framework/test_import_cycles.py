"""No import cycles among the project's modules (issue 16), deferred imports included.

An import cycle makes the import order matter and hides which module owns what. Two graphs are
checked: the module-level imports (a cycle there can fail at import time), and every import that can
run, including those deferred inside functions (for numba start-up time or optional dependencies):
a deferred cycle cannot fail, but it still means two modules each need the other, so neither can be
understood or replaced alone. Not counted: ``if TYPE_CHECKING:`` imports (annotations only) and the
body of ``if __name__ == "__main__":`` (it runs in the ``__main__`` module, never on import).
"""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def _modules() -> dict[str, Path]:
    out = {}
    for path in [*(REPO / "framework").rglob("*.py"), *(REPO / "plugins").rglob("*.py")]:
        name = ".".join(path.relative_to(REPO).with_suffix("").parts)
        out[name.removesuffix(".__init__")] = path
    return out


def _is_static_only(node: ast.AST) -> bool:
    """``if TYPE_CHECKING:`` or ``if __name__ == "__main__":``: imports that never run on import."""
    if not isinstance(node, ast.If):
        return False
    test = node.test
    if isinstance(test, ast.Name | ast.Attribute):
        return (test.id if isinstance(test, ast.Name) else test.attr) == "TYPE_CHECKING"
    return (isinstance(test, ast.Compare) and isinstance(test.left, ast.Name) and test.left.id == "__name__"
            and any(isinstance(c, ast.Constant) and c.value == "__main__" for c in test.comparators))


def _runtime_nodes(tree: ast.Module) -> list[ast.AST]:
    """Every node that can run, at any depth, skipping the branches of :func:`_is_static_only`."""
    out, todo = [], list(tree.body)
    while todo:
        node = todo.pop()
        if _is_static_only(node):
            todo.extend(node.orelse)
            continue
        out.append(node)
        todo.extend(ast.iter_child_nodes(node))
    return out


def _module_level_imports(name: str, path: Path, known: dict[str, Path], deferred: bool = False) -> set[str]:
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    tree = ast.parse(path.read_text())
    for node in _runtime_nodes(tree) if deferred else tree.body:
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parts, base] if base else parts)
            for alias in node.names:
                found.add(f"{base}.{alias.name}" if f"{base}.{alias.name}" in known else base)
    return {m for m in found if m in known and m != name}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.append(member)
                        if member == node:
                            break
                    if len(component) > 1:
                        out.append(sorted(component))
            elif child not in index:
                index[child] = low[child] = len(index)
                stack.append(child)
                on_stack.add(child)
                work.append((child, iter(sorted(graph[child]))))
            elif child in on_stack:
                low[node] = min(low[node], index[child])
    return out


def test_the_cycle_finder_finds_a_cycle() -> None:
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_the_project_has_no_import_cycle() -> None:
    known = _modules()
    assert len(known) > 100
    graph = {name: _module_level_imports(name, path, known) for name, path in known.items()}
    assert not _cycles(graph)


def test_the_project_has_no_import_cycle_counting_deferred_imports() -> None:
    known = _modules()
    graph = {name: _module_level_imports(name, path, known, deferred=True) for name, path in known.items()}
    assert not _cycles(graph)


def test_deferred_imports_are_seen_and_type_checking_ones_are_not(tmp_path: Path) -> None:
    source = ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import framework.runner\n"
              "def f():\n    import framework.config\n"
              "if __name__ == '__main__':\n    import framework.modes\n")
    path = tmp_path / "m.py"
    path.write_text(source)
    known = {"framework.runner": path, "framework.config": path, "framework.modes": path, "m": path}
    assert _module_level_imports("m", path, known, deferred=True) == {"framework.config"}
    assert _module_level_imports("m", path, known) == set()
