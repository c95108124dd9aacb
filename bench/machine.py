"""The machine and the tree behind ``bench/run.py``'s figures: CPU, cores, versions, commit, load.

Why a module of its own: a figure is only as good as what is known about where it was measured, and the
rules about that — a load above the cores makes a figure noisy, a tree with uncommitted changes is no
commit's figure — are decisions that tests pin without running a benchmark.
"""

from __future__ import annotations

import os
import platform
import subprocess
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def load_average() -> list[float] | None:
    """The 1-, 5- and 15-minute load averages (None where the platform has none)."""
    return list(os.getloadavg()) if hasattr(os, "getloadavg") else None


def is_noisy(loads: list[list[float] | None], cores: int | None) -> bool:
    """Whether any 1-minute load in ``loads`` exceeded ``cores``: other work competed for the cores."""
    return bool(cores) and any(load is not None and load[0] > cores for load in loads)


def mark_noisy(data: dict[str, Any], cores: int | None) -> None:
    """Set ``noisy`` on every figure of a part: from the figure's own ``load_average`` when it has one
    (measured around that figure), else from the part's start and end loads."""
    part_loads = [data.get("load_average", {}).get("start"), data.get("load_average", {}).get("end")]
    for figure in data.get("figures", {}).values():
        own = figure.get("load_average")
        figure["noisy"] = is_noisy([own.get("start"), own.get("end")] if own else part_loads, cores)


def tree_is_dirty(ignore: Path | None = None) -> bool | None:
    """Uncommitted changes to tracked files, apart from ``ignore`` (the results file itself); None without git."""
    status = _git("status", "--porcelain", "--untracked-files=no")
    if status is None:
        return None
    ignored = str(ignore.resolve().relative_to(ROOT)) if ignore is not None and _inside_root(ignore) else None
    return any(line[3:].strip() != ignored for line in status.splitlines() if line.strip())


def _inside_root(path: Path) -> bool:
    try:
        path.resolve().relative_to(ROOT)
    except ValueError:
        return False
    return True


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _git(*args: str) -> str | None:
    try:
        result = subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return result.stdout.strip() if result.returncode == 0 else None


def _version(package: str) -> str | None:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None


def facts(results_file: Path | None = None) -> dict[str, Any]:
    """What a figure depends on besides the code: CPU, cores, library versions, commit, load.

    ``git_dirty`` matters here: other work in the tree changes the code being measured. The load
    average says whether something else was running (the figures are only as quiet as the machine).
    """
    import numba

    try:
        memory = next(line.split(":", 1)[1].strip() for line in Path("/proc/meminfo").read_text().splitlines()
                      if line.startswith("MemTotal"))
    except (OSError, StopIteration):
        memory = None
    return {
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "cpu_model": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "usable_cores": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "memory": memory,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": _version("numpy"),
        "numba": _version("numba"),
        "scipy": _version("scipy"),
        "hydra_core": _version("hydra-core"),
        "numba_threads_main_process": numba.config.NUMBA_NUM_THREADS,
        "git_commit": _git("rev-parse", "HEAD"),
        "git_dirty": tree_is_dirty(results_file),
        "load_average_at_start": load_average(),
    }
