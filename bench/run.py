"""All of PersistBench's performance figures in one command: ``python bench/run.py`` → ``bench/results.json``.

Why one command: the figures quoted in the README (tracker frames/s, VoxelJones ms/frame, evaluation
time, simulator sweeps/s, wall time of a paper-table block) were measured by separate scripts, at
different times, on different code. This runs them together on one commit and records the machine,
so a figure can be re-measured and compared; each is the median of ``--repeats`` runs with the min,
the max and every value, because on a shared 2-core machine a single timing is not a figure.

Parts (``--only name[,name]``):

* ``trackers``: ``Tracker.step`` frames/s on the PointRCNN detections of the paper scenes
  (``bench_trackers``; in this process, 2 numba threads).
* ``voxeljones``: VoxelJones ms/frame, full and subselected, real and simulated frames, on one core
  (``bench_voxeljones`` in a subprocess with ``NUMBA_NUM_THREADS=1`` and BLAS/OpenMP threads at 1, so
  that this process keeps its threads for the other parts).
* ``evaluation``: seconds to re-score the paper scenes of ``results/runs/pointrcnn/pdfmht`` from its
  written tables (``python -m framework.evaluation``'s ``rescore``: reading tables and labels plus
  ``evaluate_scenes``); the run is produced first with ``run.py`` if it has no ``metrics.json``.
* ``simulator``: simulated lidar sweeps/s (``bench_lidar``; its kernels are serial).
* ``block``: wall time of the PointRCNN block of the paper table (4 runs) with 1 and with 2 jobs,
  with ``--block-command`` (the Hydra multirun, default) or, when that command fails or is given as
  ``''``, 4 ``python run.py`` subprocesses 1 or 2 at a time. Every run writes into a fresh temporary
  ``results_dir``, so nothing under ``results/`` is touched.

``--quick``: 1 repeat and fewer frames (30 per scene for the trackers, 2 VoxelJones frames per set,
5 simulated sweeps, scene 0 frames 0-39 for the block) — a smoke test; its figures are not comparable
with a full run's. A part that fails is recorded as ``{"error": ...}`` and the others still run;
``results.json`` is rewritten (atomically) after every part, with ``"complete": false`` until the end.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

from framework.io import atomic_write_json

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "bench"
RUN_PY = ROOT / "run.py"
PARTS = ("trackers", "voxeljones", "evaluation", "simulator", "block")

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
EVALUATION_RUN = ROOT / "results" / "runs" / "pointrcnn" / "pdfmht"
LIDAR_CACHE = ROOT / "results" / "cache" / "lidar"
#: Environment of the one-core VoxelJones subprocess.
ONE_CORE_ENV = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                "MKL_NUM_THREADS": "1"}
_STARTED = time.perf_counter()


def log(message: str) -> None:
    """Progress on stderr (stdout carries only the final table, so it can be redirected cleanly)."""
    print(f"[{time.perf_counter() - _STARTED:7.1f}s] {message}", file=sys.stderr, flush=True)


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


# --------------------------------------------------------------------------------------------- machine facts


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


def machine_facts() -> dict[str, Any]:
    """What a figure depends on besides the code: CPU, cores, library versions, commit, load.

    ``git_dirty`` matters here: other work in the tree changes the code being measured. The load
    average says whether something else was running (the figures are only as quiet as the machine).
    """
    import numba

    status = _git("status", "--porcelain", "--untracked-files=no")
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
        "git_dirty": bool(status) if status is not None else None,
        "load_average_at_start": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
    }


# --------------------------------------------------------------------------------------------- parts


def bench_trackers_part(args: argparse.Namespace) -> dict[str, Any]:
    """Tracker frames/s; one tracker's failure is recorded beside the others' figures."""
    bench_trackers = _import_bench("bench_trackers")
    max_frames = 30 if args.quick else None
    log(f"trackers: preparing the PointRCNN detections of the paper scenes"
        f"{f' (first {max_frames} frames of each)' if max_frames else ''}")
    scenes = bench_trackers.prepare("pointrcnn", max_frames)
    figures: dict[str, Any] = {}
    for item in bench_trackers.DEFAULT_TRACKERS:
        name, values = bench_trackers.parse_tracker(item)
        log(f"trackers: {item} × {args.repeats}")
        try:
            figures[item] = summary(bench_trackers.tracker_rates(name, values, scenes, args.repeats))
        except Exception as error:  # one tracker's bug must not cost the others' figures
            figures[item] = {"error": error_text(error), "traceback": traceback.format_exc()}
    return {"unit": "frames/s", "figures": figures, "scenes": len(scenes),
            "frames": sum(len(frames) for _, frames in scenes),
            "note": "Tracker.step only (detections read once beforehand); numba compilation stepped outside"}


def bench_voxeljones_part(args: argparse.Namespace) -> dict[str, Any]:
    """VoxelJones ms/frame on one core, measured in a child so the thread limit stays the child's."""
    with tempfile.TemporaryDirectory(prefix="pb-bench-vj-") as tmp:
        out = Path(tmp) / "voxeljones.json"
        argv = [sys.executable, str(BENCH / "bench_voxeljones.py"), "--repeats", str(args.repeats),
                "--cache", str(LIDAR_CACHE), "--json", str(out)]
        if args.quick:
            argv += ["--frames", "2"]
        log(f"voxeljones: {shlex.join(argv)} (NUMBA_NUM_THREADS=1)")
        _run_checked(argv, args.timeout, ONE_CORE_ENV)
        raw = json.loads(out.read_text())
    figures = {key: {**summary(figure["ms_per_frame"]), "frames": figure["frames"]} for key, figure in raw.items()}
    return {"unit": "ms/frame", "figures": figures, "env": ONE_CORE_ENV,
            "note": "mean per frame of each repeat; subselect = a third of the check tiles (choice included)"}


def bench_evaluation_part(args: argparse.Namespace) -> dict[str, Any]:
    """Seconds to re-score the PointRCNN/PDFMHT run of the paper scenes from its written tables."""
    from framework.evaluation.__main__ import rescore

    produced = False
    if not (EVALUATION_RUN / "metrics.json").is_file():
        argv = [sys.executable, str(RUN_PY), "detector=pointrcnn", "tracker=pdfmht", "progress=false"]
        log(f"evaluation: {EVALUATION_RUN.relative_to(ROOT)} has no metrics.json; producing it: {shlex.join(argv)}")
        _run_checked(argv, args.timeout)
        produced = True
    stored = json.loads((EVALUATION_RUN / "metrics.json").read_text())
    first_call = None
    if not args.quick:  # the first call pays imports and numba cache loads; keep it out of the figure
        log("evaluation: warm-up re-score")
        start = time.perf_counter()
        rescore(EVALUATION_RUN)
        first_call = time.perf_counter() - start
    seconds = []
    metrics: dict[str, Any] = {}
    for repeat in range(args.repeats):
        log(f"evaluation: re-score {repeat + 1}/{args.repeats}")
        start = time.perf_counter()
        metrics = rescore(EVALUATION_RUN)
        seconds.append(time.perf_counter() - start)
    return {"unit": "s", "figures": {"paper scenes": summary(seconds)},
            "run_dir": str(EVALUATION_RUN.relative_to(ROOT)), "produced_run": produced,
            "first_call_seconds": first_call, "frames": stored.get("frames"),
            "n_gt": stored.get("n_gt"), "matches_stored_mota": metrics.get("mota") == stored.get("mota"),
            "note": "framework.evaluation rescore: read estimates, predictions and labels, then evaluate_scenes"}


def bench_simulator_part(args: argparse.Namespace) -> dict[str, Any]:
    """Simulated lidar sweeps/s of scene 0 (serial kernels: a one-core figure)."""
    bench_lidar = _import_bench("bench_lidar")
    frames = 5 if args.quick else 50
    log(f"simulator: {frames} sweeps of scene 0 × {args.repeats}")
    rates = bench_lidar.sweep_rates(0, frames, args.repeats)
    return {"unit": "sweeps/s", "figures": {"scene 0": summary(rates)}, "frames": frames,
            "note": "frame 0 simulated once first (compilation, static world) outside the timing"}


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


PART_FUNCTIONS: dict[str, Callable[[argparse.Namespace], dict[str, Any]]] = {
    "trackers": bench_trackers_part,
    "voxeljones": bench_voxeljones_part,
    "evaluation": bench_evaluation_part,
    "simulator": bench_simulator_part,
    "block": bench_block_part,
}


# --------------------------------------------------------------------------------------------- output


def _number(value: float) -> str:
    """Three significant digits or so, whatever the magnitude (5599 frames/s and 0.21 s in one column)."""
    if value >= 100:
        return f"{value:,.0f}"
    if value >= 10:
        return f"{value:.1f}"
    return f"{value:.2f}"


def format_table(results: dict[str, Any]) -> str:
    """The figures as a plain-text table: one line per figure, errors in place of numbers."""
    rows = [("part", "figure", "unit", "median", "min", "max", "n")]
    for part, data in results["parts"].items():
        if "error" in data:
            rows.append((part, "-", "-", f"ERROR {data['error'].splitlines()[0][:70]}", "", "", ""))
            continue
        for name, figure in data["figures"].items():
            if "error" in figure:
                rows.append((part, name, data["unit"], f"ERROR {figure['error'].splitlines()[0][:70]}", "", "", ""))
            else:
                rows.append((part, name, data["unit"], _number(figure["median"]), _number(figure["min"]),
                             _number(figure["max"]), str(figure["repeats"])))
    widths = [max(len(row[i]) for row in rows if not row[3].startswith("ERROR") or i < 3) for i in range(7)]
    lines = []
    for row in rows:
        if row[3].startswith("ERROR"):
            lines.append("  ".join(cell.ljust(w) for cell, w in zip(row[:3], widths[:3], strict=True)) + "  " + row[3])
        else:
            lines.append("  ".join(cell.ljust(w) if i < 3 else cell.rjust(w)
                                   for i, (cell, w) in enumerate(zip(row, widths, strict=True))))
    lines.insert(1, "-" * len(lines[0]))
    block = results["parts"].get("block", {})
    if "speedup_2_jobs" in block:
        how = "one Hydra multirun" if block["method"] == "command" else "separate run.py processes"
        lines.append(f"block: 2 jobs vs 1: {block['speedup_2_jobs']:.2f}× speed-up of the median ({how})")
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------- command line


def parse_parts(text: str) -> list[str]:
    """``"trackers,block"`` → ``["trackers", "block"]`` in the canonical order; unknown names are an error."""
    names = [name.strip() for name in text.split(",") if name.strip()]
    unknown = sorted(set(names) - set(PARTS))
    if unknown or not names:
        raise argparse.ArgumentTypeError(f"unknown part(s) {', '.join(unknown) or repr(text)}; "
                                         f"choose from {', '.join(PARTS)}")
    return [part for part in PARTS if part in names]


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The options; ``--quick`` means 1 repeat unless ``--repeats`` is given too."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=None, help="repeats per figure (default 3; 1 with --quick)")
    parser.add_argument("--only", type=parse_parts, default=list(PARTS), metavar="NAME[,NAME]",
                        help=f"run these parts only ({', '.join(PARTS)})")
    parser.add_argument("--quick", action="store_true", help="1 repeat, fewer frames: a smoke test")
    parser.add_argument("--block-command", default=DEFAULT_BLOCK_COMMAND,
                        help="the block as one command; {python}, {n_jobs}, {results_dir} are filled in; "
                             "'' = separate runs only (default: %(default)s)")
    parser.add_argument("--out", type=Path, default=BENCH / "results.json", help="default: bench/results.json")
    parser.add_argument("--timeout", type=float, default=3600.0, help="seconds allowed to each child process")
    args = parser.parse_args(argv)
    if args.repeats is None:
        args.repeats = 1 if args.quick else 3
    if args.repeats < 1:
        parser.error("--repeats must be at least 1")
    return args


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the chosen parts, writing the JSON after each one, and print the table."""
    args = parse_args(argv)
    results: dict[str, Any] = {
        "machine": machine_facts(),
        "options": {"repeats": args.repeats, "quick": args.quick, "only": args.only,
                    "block_command": args.block_command},
        "complete": False,
        "parts": {},
    }
    log(f"parts {', '.join(args.only)}; {args.repeats} repeat(s){'; quick' if args.quick else ''} -> {args.out}")
    for part in args.only:
        start = time.perf_counter()
        log(f"== {part}")
        try:
            data = PART_FUNCTIONS[part](args)
        except Exception as error:  # record and go on: the other parts' figures are independent
            log(f"{part} failed: {error_text(error)}")
            data = {"error": error_text(error), "traceback": traceback.format_exc()}
        data["seconds"] = time.perf_counter() - start
        results["parts"][part] = data
        atomic_write_json(args.out, results)
    results["complete"] = True
    results["machine"]["load_average_at_end"] = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    results["elapsed_seconds"] = time.perf_counter() - _STARTED
    atomic_write_json(args.out, results)
    log(f"done in {results['elapsed_seconds']:.0f} s -> {args.out}")
    machine = results["machine"]
    print(f"{machine['cpu_model']}, {machine['usable_cores']} cores; python {machine['python']}, "
          f"numpy {machine['numpy']}, numba {machine['numba']}; {machine['git_commit'] or '?'}"
          f"{' (dirty)' if machine['git_dirty'] else ''}; {machine['date']}")
    load = machine.get("load_average_at_start")
    if load and load[0] > 0.5:
        print(f"warning: load average {load[0]:.2f} when the benchmark started; other processes share the "
              f"{machine['usable_cores']} cores and slow the figures down")
    print(format_table(results))
    return results


if __name__ == "__main__":
    main()
