"""Multirun progress and the end-of-grid report (a Hydra callback, ``hydra.callbacks.progress``).

Why a callback: the launcher (basic, joblib or submitit) owns the jobs, so the only place that
sees a grid start, each run end and the grid end — whatever the launcher — is Hydra's callback
API. It prints "run k of N done" as runs finish (N counted from the sweep overrides: comma lists,
``glob(...)`` over ``conf/row``), and when ``+experiment=paper_table`` ends it writes
``results/paper_table.{md,csv,tex}`` and the per-block figures.

Progress across processes: each finished job drops a marker in ``<sweep dir>/.progress`` (cleared when the
grid starts) holding its run directory and overrides, so joblib workers and Slurm jobs count the same way,
and the grid's end can print (and write to ``<sweep dir>/summary.md``) a table of exactly its own runs.
"""

from __future__ import annotations

import fnmatch
import json
import logging
import os
import sys
import time
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from framework.io import atomic_write_text
from framework.rows import CONF_ROW

log = logging.getLogger("persistbench")
TOTAL_ENV = "PERSISTBENCH_MULTIRUN_TOTAL"
#: Names this grid (set when it starts, inherited by workers): a failed run records it in its
#: ``failed.json``, and only this grid's failures decide its exit status.
GRID_ENV = "PERSISTBENCH_GRID_ID"


def grid_id() -> str:
    """The running grid's id ("" outside a multirun)."""
    return os.environ.get(GRID_ENV, "")


def failures_of_grid(sweep_dir: Path, grid: str) -> list[Path]:
    """``failed.json`` files below ``sweep_dir`` written by the grid ``grid`` (stale ones of earlier grids,
    and unreadable ones, are left out)."""
    out = []
    for path in sorted(Path(sweep_dir).rglob("failed.json")):
        try:
            record = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            continue
        if isinstance(record, dict) and record.get("grid") == grid:
            out.append(path)
    return out


def count_jobs(sweep: dict[str, str], row_dir: Path = CONF_ROW) -> int | None:
    """Number of jobs of a basic sweep ``key → value`` (None when it cannot tell, e.g. ranges)."""
    total = 1
    for key, value in sweep.items():
        value = str(value).strip()
        if value.startswith("glob(") and value.endswith(")"):
            if key.lstrip("+") != "row":
                return None
            include, exclude = _glob_patterns(value[5:-1])
            names = [p.stem for p in row_dir.glob("*.yaml")]
            total *= len({n for n in names if any(fnmatch.fnmatch(n, pat) for pat in include)
                          and not any(fnmatch.fnmatch(n, pat) for pat in exclude)})
        elif value.startswith(("range(", "interval(", "choice(")):
            return None
        else:
            total *= _top_level_items(value)
    return total


def _glob_patterns(inner: str) -> tuple[list[str], list[str]]:
    """Hydra's ``glob(include, exclude=...)`` arguments as pattern lists (each a name or ``[a,b]``)."""
    args, depth, start = [], 0, 0
    for i, char in enumerate(inner + ","):
        depth += char == "["
        depth -= char == "]"
        if char == "," and depth == 0:
            args.append(inner[start:i].strip())
            start = i + 1
    include: list[str] = []
    exclude: list[str] = []
    for position, arg in enumerate(args):
        target = exclude if arg.startswith("exclude=") or position == 1 else include
        arg = arg.removeprefix("exclude=").removeprefix("include=").strip()
        target.extend(p.strip() for p in arg.strip("[]").split(",") if p.strip())
    return include, exclude


def _top_level_items(value: str) -> int:
    """Comma-separated items outside brackets and quotes: ``[1,2],[3]`` is 2 choices."""
    depth, quote, items = 0, "", 1
    for char in value:
        if quote:
            quote = "" if char == quote else quote
        elif char in "\"'":
            quote = char
        elif char in "[{(":
            depth += 1
        elif char in "]})":
            depth -= 1
        elif char == "," and depth == 0:
            items += 1
    return items


def _sweep_of(config: DictConfig) -> dict[str, str]:
    """The swept keys: the experiment's ``hydra.sweeper.params`` updated by command-line sweeps."""
    sweep = {str(k): str(v) for k, v in (OmegaConf.select(config, "hydra.sweeper.params") or {}).items()}
    for override in OmegaConf.select(config, "hydra.overrides.task") or []:
        key, _, value = str(override).partition("=")
        if _top_level_items(value) > 1 or value.startswith("glob(") or key in sweep:
            sweep[key] = value  # a single command-line value of a swept key replaces the sweep
    return sweep


def _is_experiment(config: DictConfig, name: str) -> bool:
    """Whether the grid was started with ``+experiment=<name>``."""
    overrides = [str(o) for o in OmegaConf.select(config, "hydra.overrides.task") or []]
    return any(o.lstrip("+") == f"experiment={name}" for o in overrides)


def _prime_heldout(config: DictConfig) -> None:
    """Re-score the held-out pairs this job completes, in this worker (best effort: the table's end redoes
    what is missing, so a failure here only costs time)."""
    from framework.reports.paper_table import prime_heldout

    try:
        prime_heldout(Path(str(config.hydra.runtime.output_dir)), Path(str(config.results_dir)))
    except Exception as error:  # never lose a finished run to an optional speed-up
        log.warning("held-out re-scoring deferred to the table (%s: %s)", type(error).__name__, error)


class MultirunReport(Callback):
    """Runs done / to do while a grid runs; the paper table when the paper-table grid ends."""

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        self._start = time.perf_counter()
        marks = Path(config.hydra.sweep.dir) / ".progress"
        marks.mkdir(parents=True, exist_ok=True)
        for old in marks.glob("*"):
            old.unlink()
        os.environ[GRID_ENV] = f"{os.getpid()}-{time.time_ns()}"
        total = count_jobs(_sweep_of(config))
        os.environ[TOTAL_ENV] = "" if total is None else str(total)  # inherited by launched workers
        print(f"multirun: {total if total is not None else '?'} runs to do (finished runs with the same config "
              "hash are skipped; force=true reruns)", flush=True)

    def on_job_end(self, config: DictConfig, job_return: Any, **kwargs: Any) -> None:
        if str(OmegaConf.select(config, "hydra.mode", default="")) != "RunMode.MULTIRUN":
            return  # a single run: nothing to count
        num = OmegaConf.select(config, "hydra.job.num", default=None)
        try:
            marks = Path(config.hydra.sweep.dir) / ".progress"
            marks.mkdir(parents=True, exist_ok=True)
            mark = {"dir": str(OmegaConf.select(config, "hydra.runtime.output_dir", default="") or ""),
                    "overrides": _run_overrides(OmegaConf.select(config, "hydra.overrides.task", default=None))}
            atomic_write_text(marks / f"{num}", json.dumps(mark))
            done = len(list(marks.glob("*")))
        except OSError:
            return
        total = os.environ.get(TOTAL_ENV) or "?"
        status = getattr(getattr(job_return, "status", None), "name", "")
        failed = " FAILED (see its log)" if status == "FAILED" else ""
        print(f"multirun: run {done} of {total} done{failed} ({config.hydra.job.override_dirname})", flush=True)
        if not failed and _is_experiment(config, "paper_table"):
            _prime_heldout(config)

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        seconds = time.perf_counter() - getattr(self, "_start", time.perf_counter())
        failed = failures_of_grid(Path(config.hydra.sweep.dir), grid_id())
        print(f"multirun: finished in {seconds:.0f} s, {len(failed)} failed run(s)", flush=True)
        _print_summary(Path(config.hydra.sweep.dir))
        if _is_experiment(config, "real_vs_sim"):
            from framework.reports.real_vs_sim import to_markdown as real_vs_sim_markdown
            from framework.reports.real_vs_sim import write_real_vs_sim

            results_dir = Path(str(config.results_dir))
            print(real_vs_sim_markdown(write_real_vs_sim(results_dir)), flush=True)
            print(f"real vs simulated -> {results_dir / 'real_vs_sim' / 'scene0.md'} (.csv, figures)", flush=True)
        if _is_experiment(config, "paper_table"):
            from framework.reports.paper_table import to_markdown, write_paper_table

            results_dir = Path(str(config.results_dir))
            table = write_paper_table(results_dir)
            print(to_markdown(table), flush=True)
            print(f"paper table -> {results_dir / 'paper_table.md'} (.csv, .tex)", flush=True)
        if failed:
            for path in failed:
                print(f"multirun: FAILED {path.parent}: {json.loads(path.read_text()).get('error')}", flush=True)
            sys.exit(1)  # finished runs are kept; rerunning the command redoes only the failed and missing ones


#: Overrides that say where or how a run is shown, not what it runs: left out of the summary table.
_NOT_OF_THE_RUN = ("results_dir", "progress", "force", "hydra.")


def _run_overrides(task: Any) -> str:
    """A job's command-line overrides that describe the run, space-separated."""
    items = [str(x) for x in (task or [])]
    return " ".join(x for x in items if not x.lstrip("+~").startswith(_NOT_OF_THE_RUN))


def grid_runs(sweep_dir: Path) -> list[dict[str, Any]]:
    """The runs of the grid that just ended, in job order, from its ``.progress`` markers.

    Each is ``{"num", "dir", "overrides", "metrics"}`` (``metrics`` None for a failed or unreadable run).
    """
    runs = []
    marks = Path(sweep_dir) / ".progress"
    for path in sorted(marks.glob("*"), key=lambda p: (len(p.name), p.name)):
        try:
            mark = json.loads(path.read_text() or "{}")
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            mark = {}
        metrics = None
        run_dir = Path(mark["dir"]) if mark.get("dir") else None
        if run_dir is not None and (run_dir / "metrics.json").is_file():
            try:
                metrics = json.loads((run_dir / "metrics.json").read_text())
            except (OSError, UnicodeDecodeError, json.JSONDecodeError):
                metrics = None
        runs.append({"num": path.name, "dir": run_dir, "overrides": mark.get("overrides", ""), "metrics": metrics})
    return runs


def summary_markdown(runs: list[dict[str, Any]]) -> str:
    """The grid's summary: one row per run (detector/tracker[-variant], overrides, MOTA, HOTA, IDF1, CLEAR IDS,
    n_gt)."""
    lines = ["| run | overrides | MOTA | HOTA | IDF1 | CLEAR IDS | n_gt |", "|---|---|---|---|---|---|---|"]
    for run in runs:
        m = run["metrics"]
        overrides = f"`{run['overrides']}`" if run["overrides"] else ""
        if m is None:
            name = run["dir"].relative_to(run["dir"].parents[1]) if run["dir"] is not None else f"job {run['num']}"
            lines.append(f"| {name} | {overrides} | FAILED | | | | |")
            continue
        name = f"{m.get('detector')}/{m.get('tracker')}" + (f"-{m['variant']}" if m.get("variant") else "")
        cells = [f"{m.get(k, float('nan')):.1f}" for k in ("mota", "hota", "idf1")]
        lines.append(f"| {name} | {overrides} | {' | '.join(cells)} | {m.get('clear_id_switches', '')} | "
                     f"{m.get('n_gt', '')} |")
    return "\n".join(lines) + "\n"


def _print_summary(sweep_dir: Path) -> None:
    """Print the grid's summary table and write it to ``<sweep dir>/summary.md`` (nothing for an empty grid)."""
    try:
        runs = grid_runs(sweep_dir)
        if not runs:
            return
        table = summary_markdown(runs)
        atomic_write_text(Path(sweep_dir) / "summary.md", table)
    except OSError as error:
        log.warning("multirun summary not written: %s", error)
        return
    print(table + f"multirun summary -> {Path(sweep_dir) / 'summary.md'}", flush=True)
