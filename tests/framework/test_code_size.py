"""Size limits of the code base (issue 16, item 6): modules up to ~450 lines, functions up to ~80.

Why: a module that a newcomer can read in one sitting, and a function that fits on a screen, are what make
the code something others can carry on. Some code is long for a reason (a numba kernel that must stay one
function so that its loops fuse, a table of cases); such code says so in its docstring, in a sentence that
starts with ``Size:``, and the check accepts it. The check parses the source with :mod:`ast`, so it needs
nothing imported.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
MAX_MODULE_LINES = 450
MAX_FUNCTION_LINES = 80
REASON = "Size:"


def _sources() -> list[Path]:
    return sorted([*REPO.joinpath("framework").rglob("*.py"), *REPO.joinpath("plugins").rglob("*.py"),
                   REPO / "run.py"])


def oversized(path: Path, source: str | None = None) -> list[str]:
    """The size problems of one module: ``"<path>: <what> has N lines"`` for each limit broken without a reason."""
    text = path.read_text(encoding="utf-8") if source is None else source
    tree = ast.parse(text, filename=str(path))
    name = path.relative_to(REPO) if path.is_absolute() else path
    problems = []
    n_lines = len(text.splitlines())
    if n_lines > MAX_MODULE_LINES and REASON not in (ast.get_docstring(tree) or ""):
        problems.append(f"{name}: module has {n_lines} lines (limit {MAX_MODULE_LINES}, or a '{REASON}' reason)")
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            length = node.end_lineno - node.lineno + 1
            if length > MAX_FUNCTION_LINES and REASON not in (ast.get_docstring(node) or ""):
                problems.append(f"{name}:{node.lineno}: function {node.name} has {length} lines "
                                f"(limit {MAX_FUNCTION_LINES}, or a '{REASON}' reason)")
    return problems


@pytest.mark.parametrize("path", _sources(), ids=lambda p: str(p.relative_to(REPO)))
def test_modules_and_functions_stay_small_or_say_why(path: Path) -> None:
    assert oversized(path) == []


def test_the_size_check_catches_a_long_function_and_accepts_a_stated_reason() -> None:
    body = "".join(f"    x{i} = {i}\n" for i in range(MAX_FUNCTION_LINES))
    long_function = f"def f():\n{body}"
    reasoned = f'def f():\n    """Size: one numba kernel, its loops must fuse."""\n{body}'
    assert len(oversized(Path("m.py"), long_function)) == 1
    assert oversized(Path("m.py"), reasoned) == []


def test_the_size_check_catches_a_long_module() -> None:
    assert len(oversized(Path("m.py"), "x = 1\n" * (MAX_MODULE_LINES + 1))) == 1
