"""What every part of ``bench/run.py`` shares: progress lines, figure summaries, child processes.

A module of its own so that the parts (``bench/part_*.py``) and the command (``bench/run.py``) can
import it without importing each other.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import shlex
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "bench"
RUN_PY = ROOT / "run.py"
_STARTED = time.perf_counter()


def elapsed() -> float:
    """Seconds since the benchmark started."""
    return time.perf_counter() - _STARTED


def log(message: str) -> None:
    """Progress on stderr (stdout carries only the final table, so it can be redirected cleanly)."""
    print(f"[{elapsed():7.1f}s] {message}", file=sys.stderr, flush=True)


def summary(values: list[float]) -> dict[str, Any]:
    """Median, min, max and repeat count of a figure, keeping every value (the spread is part of the figure)."""
    return {"median": statistics.median(values), "min": min(values), "max": max(values), "repeats": len(values),
            "values": list(values)}


def error_text(error: BaseException) -> str:
    """One line for the table and the JSON."""
    return f"{type(error).__name__}: {error}".strip()


def _import_bench(name: str) -> Any:
    """Import a sibling bench script; ``bench/`` is appended to ``sys.path``, never put first, so that
    ``import run`` elsewhere in the process still finds the project's ``run.py``."""
    if str(BENCH) not in sys.path:
        sys.path.append(str(BENCH))
    return importlib.import_module(name)


def _import_bench_file(stem: str, as_name: str) -> Any:
    """Import ``bench/<stem>.py`` under ``as_name`` (``profile`` is also a standard-library module)."""
    if as_name in sys.modules:
        return sys.modules[as_name]
    spec = importlib.util.spec_from_file_location(as_name, BENCH / f"{stem}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[as_name] = module
    spec.loader.exec_module(module)
    return module


def _subprocess_env(extra: dict[str, str] | None = None) -> dict[str, str]:
    """The child environment: Agg backend for the runs' figures (no display), plus ``extra``."""
    return {**os.environ, "MPLBACKEND": "Agg", **(extra or {})}


def _tail(text: str, lines: int = 6) -> str:
    """The last non-empty lines of a child's output (progress bars redraw with ``\\r``: keep the last draw)."""
    kept = [line.rsplit("\r", 1)[-1] for line in text.splitlines() if line.strip()]
    return "\n".join(kept[-lines:])


def _run_checked(argv: list[str], timeout: float, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """Run a child in the project root; a non-zero exit raises with the tail of its stderr."""
    result = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=timeout,
                            env=_subprocess_env(env))
    if result.returncode != 0:
        raise RuntimeError(f"exit {result.returncode}: {shlex.join(argv)}\n{_tail(result.stderr or result.stdout)}")
    return result
