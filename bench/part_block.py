"""The ``block`` part of ``bench/run.py``: wall time of the PointRCNN paper-table block, 1 and 2 jobs.

The block runs as one Hydra multirun (``--block-command``, default :data:`DEFAULT_BLOCK_COMMAND`) or,
when that command fails or is given as ``''``, as the :data:`BLOCK_RUNS` ``python run.py``
subprocesses 1 or 2 at a time. Every run writes into a fresh temporary ``results_dir``, so nothing
under ``results/`` is touched.
"""

from __future__ import annotations

import argparse
import shlex
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from bench_util import ROOT, RUN_PY, _run_checked, _subprocess_env, error_text, log, summary

#: The paper-table block as one Hydra multirun (``conf/experiment/paper_table.yaml``). Split with
#: shlex; ``{python}``, ``{n_jobs}`` and ``{results_dir}`` are filled in per token.
DEFAULT_BLOCK_COMMAND = ("{python} run.py +experiment=paper_table '+row=glob(pointrcnn-*)' hydra/launcher=joblib "
                         "hydra.launcher.n_jobs={n_jobs} force=true results_dir={results_dir}")
#: The same block as separate runs (the fallback): overrides after ``detector=pointrcnn``.
BLOCK_RUNS: tuple[tuple[str, ...], ...] = (
    ("tracker=pdfmht",),
    ("tracker=pdfmht", "tracker.detectability=false"),
    ("tracker=pdfmht", "tracker.genuity=false"),
    ("tracker=ab3dmot",),
)
BLOCK_JOBS = (1, 2)
#: --quick: one short scene instead of the paper scenes (the same override the experiment tests use).
QUICK_BLOCK_OVERRIDES = ('dataset.scenes=["0:0-40"]',)


def block_command_argv(template: str, n_jobs: int, results_dir: Path, quick: bool) -> list[str]:
    """The block command as argv: ``template`` split with shlex, placeholders filled per token
    (so a temporary path with spaces stays one argument), quick-mode overrides appended."""
    argv = [token.format(python=sys.executable, n_jobs=n_jobs, results_dir=results_dir)
            for token in shlex.split(template)]
    return argv + list(QUICK_BLOCK_OVERRIDES if quick else ())


def fallback_run_argv(overrides: tuple[str, ...], results_dir: Path, force: bool, quick: bool) -> list[str]:
    """One run of the block as its own ``python run.py`` command."""
    return [sys.executable, str(RUN_PY), "detector=pointrcnn", *overrides, f"results_dir={results_dir}",
            *(["force=true"] if force else []), *(QUICK_BLOCK_OVERRIDES if quick else ())]


def run_accepts_force(timeout: float) -> bool:
    """Whether ``run.py`` has a ``force`` key: only Hydra's "Could not override 'force'" says no.

    Any other failure (a broken run.py) answers yes, so the real runs fail with the real error.
    """
    result = subprocess.run([sys.executable, str(RUN_PY), "force=true", "--cfg", "job"], cwd=ROOT,
                            capture_output=True, text=True, timeout=timeout, env=_subprocess_env())
    return not (result.returncode != 0 and "Could not override 'force'" in result.stderr + result.stdout)


def count_metrics(results_dir: Path) -> int:
    """How many runs finished under ``results_dir`` (``metrics.json`` is written last)."""
    return len(list((results_dir / "runs").rglob("metrics.json")))


def time_block_command(template: str, n_jobs: int, timeout: float, quick: bool) -> tuple[float, int]:
    """Wall seconds of the block command and how many runs it finished; raises if it failed or finished none."""
    with tempfile.TemporaryDirectory(prefix="pb-bench-block-") as tmp:
        argv = block_command_argv(template, n_jobs, Path(tmp), quick)
        start = time.perf_counter()
        _run_checked(argv, timeout)
        seconds = time.perf_counter() - start
        finished = count_metrics(Path(tmp))
    if finished == 0:
        raise RuntimeError(f"{shlex.join(argv)} exited 0 but finished no run")
    return seconds, finished


def time_block_fallback(n_jobs: int, force: bool, timeout: float, quick: bool) -> tuple[float, int]:
    """Wall seconds of the 4 block runs as subprocesses, ``n_jobs`` at a time (all launched, then waited)."""
    with tempfile.TemporaryDirectory(prefix="pb-bench-block-") as tmp:
        results_dir = Path(tmp)

        def one(overrides: tuple[str, ...]) -> None:
            _run_checked(fallback_run_argv(overrides, results_dir, force, quick), timeout)
            log(f"block: finished {' '.join(overrides)}")

        start = time.perf_counter()
        with ThreadPoolExecutor(max_workers=n_jobs) as pool:
            futures = [pool.submit(one, overrides) for overrides in BLOCK_RUNS]
            failures = [future.exception() for future in futures]
        seconds = time.perf_counter() - start
        finished = count_metrics(results_dir)
    errors = [error_text(failure) for failure in failures if failure is not None]
    if errors:
        raise RuntimeError("; ".join(errors))
    return seconds, finished


def bench_block_part(args: argparse.Namespace) -> dict[str, Any]:
    """Wall time of the PointRCNN paper-table block with 1 and 2 jobs.

    The block command is tried once; if it fails, every measurement uses the fallback (one method
    for all figures, so 1 and 2 jobs stay comparable) and the command's error is recorded.
    """
    out: dict[str, Any] = {"unit": "s (wall)", "figures": {}, "runs": len(BLOCK_RUNS)}
    method = "command" if args.block_command else "fallback"
    force = True
    if args.block_command:
        out["command"] = args.block_command
    for n_jobs in BLOCK_JOBS:
        label = f"{n_jobs} job{'s' if n_jobs > 1 else ''}"
        seconds: list[float] = []
        try:
            for repeat in range(args.repeats):
                log(f"block: {label}, repeat {repeat + 1}/{args.repeats} ({method})")
                if method == "command":
                    try:
                        wall, finished = time_block_command(args.block_command, n_jobs, args.timeout, args.quick)
                    except (RuntimeError, subprocess.TimeoutExpired) as error:
                        if seconds or out["figures"]:  # it worked before: this is a real failure
                            raise
                        out["command_error"] = error_text(error)
                        log(f"block: the block command failed, falling back to separate runs:\n{error}")
                        method = "fallback"
                if method == "fallback":
                    if "force" not in out:
                        force = run_accepts_force(args.timeout)
                        out["force"] = force
                        log(f"block: run.py {'accepts' if force else 'does not accept'} force=true")
                    wall, finished = time_block_fallback(n_jobs, force, args.timeout, args.quick)
                out["finished_runs"] = finished
                seconds.append(wall)
                log(f"block: {label}: {wall:.1f} s ({finished} runs)")
            out["figures"][label] = summary(seconds)
        except Exception as error:  # the 2-job figure is still worth having when the 1-job one failed
            out["figures"][label] = {"error": error_text(error), **({"values": seconds} if seconds else {})}
    out["method"] = method
    if method == "fallback":
        out["fallback_runs"] = [shlex.join(["python", "run.py", *fallback_run_argv(o, Path("<tmp>"), force,
                                                                               args.quick)[2:]])
                                for o in BLOCK_RUNS]
    one, two = (out["figures"].get(f"{n} job{'s' if n > 1 else ''}", {}) for n in BLOCK_JOBS)
    if "median" in one and "median" in two:
        out["speedup_2_jobs"] = one["median"] / two["median"]
    return out
