"""All of PersistBench's performance figures in one command: ``python bench/run.py`` → ``bench/results.json``.

Why one command: the figures quoted in the README (tracker frames/s, VoxelJones ms/frame, evaluation
time, simulator sweeps/s, wall time of a paper-table block) were measured by separate scripts, at
different times, on different code. This runs them together on one commit and records the machine,
so a figure can be re-measured and compared; each is the median of ``--repeats`` runs with the min,
the max and every value, because on a shared 2-core machine a single timing is not a figure.

Parts (``--only name[,name]``):

* ``trackers``: ``Tracker.step`` on the PointRCNN detections of the paper scenes, on one core
  (``tracker_frames`` in a subprocess with ``NUMBA_NUM_THREADS=1``): frames/s of each of 9 passes
  (median, min) and the *clean* figure, per frame the minimum over the passes summed over frames
  (µs/frame; robust to a shared machine's interruptions, the figure to compare before → after).
* ``voxeljones``: VoxelJones ms/frame, full and subselected, real and simulated frames, on one core
  (``bench_voxeljones`` in a subprocess with ``NUMBA_NUM_THREADS=1`` and BLAS/OpenMP threads at 1, so
  that this process keeps its threads for the other parts).
* ``evaluation``: seconds to re-score the paper scenes of ``results/runs/pointrcnn/pdfmht`` from its
  written tables (``python -m framework.evaluation``'s ``rescore``: reading tables and labels plus
  ``score_scenes``), wall and CPU seconds; the run is produced first with ``run.py`` if it has no
  ``metrics.json``.
* ``startup``: ``run.py --help`` and start-up to the first frame of a short run (``bench/part_startup.py``).
* ``simulator``: simulated lidar sweeps/s (``bench_lidar``; its kernels are serial).
* ``block``: wall time of the PointRCNN block of the paper table (4 runs) with 1 and with 2 jobs,
  with ``--block-command`` (the Hydra multirun, default) or, when that command fails or is given as
  ``''``, 4 ``python run.py`` subprocesses 1 or 2 at a time. Every run writes into a fresh temporary
  ``results_dir``, so nothing under ``results/`` is touched.

``--quick``: 1 repeat and fewer frames (30 per scene for the trackers, 2 VoxelJones frames per set,
5 simulated sweeps, scene 0 frames 0-39 for the block) — a smoke test; its figures are not comparable
with a full run's. A part that fails is recorded as ``{"error": ...}`` and the others still run;
``results.json`` is rewritten (atomically) after every part, with ``"complete": false`` until the end.

Every part records the load average at its start and end; a figure measured while the 1-minute load
exceeded the usable cores (other work competing for them) gets ``"noisy": true`` and is flagged in the
table. ``bench/results.json`` is the committed record of a commit's figures, so writing it from a tree
with uncommitted changes (other than that file) is refused unless ``--allow-dirty``; the commit and
whether the tree was dirty are recorded either way.

``--profile``: instead of the figures, a stage table per tracker — ``Tracker.step``'s callees, numba
kernel time vs Python glue (``bench/stage_profile.py``) — for ``--profile-trackers`` (default PDFMHT and
AB3DMOT); printed, and written as JSON to ``--profile-out`` if given.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import tempfile
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "bench"
# Run as a script, this file's directory comes first on sys.path; bench/ goes last instead, so that no bench
# script can shadow a standard-library or project module.
sys.path[:] = [entry for entry in sys.path if Path(entry or ".").resolve() != BENCH] + [str(BENCH)]

import machine  # noqa: E402  (bench/, found through the sys.path line above)
from bench_output import figure_note, format_table  # noqa: E402, F401  (figure_note: re-exported for tests)
from bench_util import (  # noqa: E402
    RUN_PY,
    _import_bench,
    _import_bench_file,
    _run_checked,
    elapsed,
    error_text,
    log,
    summary,
)
from part_block import (  # noqa: E402, F401  (re-exported: the tests and --help read them here)
    BLOCK_RUNS,
    DEFAULT_BLOCK_COMMAND,
    bench_block_part,
    block_command_argv,
    fallback_run_argv,
)
from part_startup import bench_startup_part  # noqa: E402

from framework.io import atomic_write_json  # noqa: E402

PARTS = ("trackers", "voxeljones", "evaluation", "startup", "simulator", "block")

DEFAULT_OUT = BENCH / "results.json"
EVALUATION_RUN = ROOT / "results" / "runs" / "pointrcnn" / "pdfmht"
LIDAR_CACHE = ROOT / "results" / "cache" / "lidar"
TRACKER_PASSES = 9
#: Environment of the one-core subprocesses (trackers, VoxelJones).
ONE_CORE_ENV = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                "MKL_NUM_THREADS": "1"}


# --------------------------------------------------------------------------------------------- parts


def bench_trackers_part(args: argparse.Namespace) -> dict[str, Any]:
    """Tracker frames/s per pass and the clean per-frame minimum, on one core, measured in a child."""
    bench_trackers = _import_bench("bench_trackers")
    passes = max(args.repeats, 2) if args.quick else max(args.repeats, TRACKER_PASSES)
    with tempfile.TemporaryDirectory(prefix="pb-bench-trk-") as tmp:
        out = Path(tmp) / "trackers.json"
        argv = [sys.executable, str(BENCH / "tracker_frames.py"), "--passes", str(passes), "--json", str(out),
                *(["--max-frames", "30"] if args.quick else []), *bench_trackers.DEFAULT_TRACKERS]
        log(f"trackers: {shlex.join(argv)} (NUMBA_NUM_THREADS=1)")
        _run_checked(argv, args.timeout, ONE_CORE_ENV)
        raw = json.loads(out.read_text())
    return tracker_figures(raw, passes)


def tracker_figures(raw: dict[str, Any], passes: int) -> dict[str, Any]:
    """The trackers part from ``tracker_frames.py``'s JSON: per tracker the passes' frames/s and the clean figure."""
    figures: dict[str, Any] = {}
    frames = None
    for item, figure in raw.items():
        if not isinstance(figure, dict):
            continue
        if "error" in figure:
            figures[item] = {"error": figure["error"], "load_average": figure.get("load_average")}
            continue
        frames = figure["frames"]
        figures[item] = {**summary(figure["pass_frames_per_s"]), "clean_us_per_frame": figure["clean_us_per_frame"],
                         "clean_frames_per_s": figure["clean_frames_per_s"], "load_average": figure["load_average"]}
    return {"unit": "frames/s", "figures": figures, "frames": frames, "passes": passes, "env": ONE_CORE_ENV,
            "note": "Tracker.step only (detections read once beforehand), one core; median/min over passes; "
                    "clean = per frame the minimum over the passes, summed over frames"}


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
    figures = {key: {**summary(figure["ms_per_frame"]), "frames": figure["frames"],
                     **({"load_average": _start_end(figure["load_average"])} if "load_average" in figure else {})}
               for key, figure in raw.items()}
    return {"unit": "ms/frame", "figures": figures, "env": ONE_CORE_ENV,
            "note": "mean per frame of each repeat; subselect = a third of the check tiles (choice included)"}


def _start_end(load: dict[str, Any]) -> dict[str, Any]:
    """``bench_voxeljones``' ``before``/``after`` loads under this file's names."""
    return {"start": load.get("start", load.get("before")), "end": load.get("end", load.get("after"))}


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
    seconds, cpu_seconds = [], []
    metrics: dict[str, Any] = {}
    for repeat in range(args.repeats):
        log(f"evaluation: re-score {repeat + 1}/{args.repeats}")
        start, start_cpu = time.perf_counter(), time.process_time()
        metrics = rescore(EVALUATION_RUN)
        seconds.append(time.perf_counter() - start)
        cpu_seconds.append(time.process_time() - start_cpu)
    return {"unit": "s", "figures": {"paper scenes": summary(seconds), "paper scenes (CPU)": summary(cpu_seconds)},
            "run_dir": str(EVALUATION_RUN.relative_to(ROOT)), "produced_run": produced,
            "first_call_seconds": first_call, "frames": stored.get("frames"),
            "n_gt": stored.get("n_gt"), "matches_stored_mota": metrics.get("mota") == stored.get("mota"),
            "note": "framework.evaluation rescore: read estimates, predictions and labels, then score them; wall "
                    "seconds, and CPU seconds of this process (less sensitive to a shared machine)"}


def bench_simulator_part(args: argparse.Namespace) -> dict[str, Any]:
    """Simulated lidar sweeps/s of scene 0 (serial kernels: a one-core figure)."""
    bench_lidar = _import_bench("bench_lidar")
    frames = 5 if args.quick else 50
    log(f"simulator: {frames} sweeps of scene 0 × {args.repeats}")
    rates = bench_lidar.sweep_rates(0, frames, args.repeats)
    return {"unit": "sweeps/s", "figures": {"scene 0": summary(rates)}, "frames": frames,
            "note": "frame 0 simulated once first (compilation, static world) outside the timing"}


PART_FUNCTIONS: dict[str, Callable[[argparse.Namespace], dict[str, Any]]] = {
    "trackers": bench_trackers_part,
    "voxeljones": bench_voxeljones_part,
    "evaluation": bench_evaluation_part,
    "startup": bench_startup_part,
    "simulator": bench_simulator_part,
    "block": bench_block_part,
}


# --------------------------------------------------------------------------------------------- output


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
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="default: bench/results.json")
    parser.add_argument("--timeout", type=float, default=3600.0, help="seconds allowed to each child process")
    parser.add_argument("--allow-dirty", action="store_true",
                        help="write bench/results.json even from a tree with uncommitted changes")
    parser.add_argument("--profile", action="store_true",
                        help="print a stage table (kernel vs glue) per tracker instead of the figures")
    parser.add_argument("--profile-trackers", nargs="+", default=None, metavar="TRACKER",
                        help="trackers to profile, name or name:key=value,... (default: pdfmht ab3dmot)")
    parser.add_argument("--profile-out", type=Path, default=None, help="also write the profiles as JSON here")
    args = parser.parse_args(argv)
    if args.repeats is None:
        args.repeats = 1 if args.quick else 3
    if args.repeats < 1:
        parser.error("--repeats must be at least 1")
    return args


def refuse_dirty(args: argparse.Namespace) -> str | None:
    """Why this run must not write its results (the committed record from uncommitted code), or None."""
    if args.allow_dirty or args.out.resolve() != DEFAULT_OUT.resolve():
        return None
    if machine.tree_is_dirty(args.out):
        return (f"the git tree has uncommitted changes: {DEFAULT_OUT.relative_to(ROOT)} would record figures "
                "of code no commit holds; commit first, write elsewhere (--out) or pass --allow-dirty")
    return None


def run_part(part: str, args: argparse.Namespace, cores: int | None) -> dict[str, Any]:
    """One part's data with its seconds and start/end load; a failure is recorded, not raised."""
    start, start_load = time.perf_counter(), machine.load_average()
    log(f"== {part} (load {start_load[0] if start_load else '?'})")
    try:
        data = PART_FUNCTIONS[part](args)
    except Exception as error:  # record and go on: the other parts' figures are independent
        log(f"{part} failed: {error_text(error)}")
        data = {"error": error_text(error), "traceback": traceback.format_exc()}
    data["seconds"] = time.perf_counter() - start
    data["load_average"] = {"start": start_load, "end": machine.load_average()}
    machine.mark_noisy(data, cores)
    return data


def run_profile(args: argparse.Namespace) -> list[dict[str, Any]]:
    """``--profile``: the stage tables of the chosen trackers, printed (and written with ``--profile-out``)."""
    profile = _import_bench_file("stage_profile", "bench_stage_profile")
    items = args.profile_trackers or list(profile.DEFAULT_PROFILED)
    log(f"profile: {', '.join(items)} over the paper scenes{' (30 frames each)' if args.quick else ''}")
    profiles = profile.profile_trackers(items, 30 if args.quick else None)
    if args.profile_out is not None:
        atomic_write_json(args.profile_out, {"machine": machine.facts(), "profiles": profiles})
    print("\n\n".join(profile.format_profile(one) for one in profiles))
    return profiles


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the chosen parts, writing the JSON after each one, and print the table."""
    args = parse_args(argv)
    if args.profile:
        return {"profiles": run_profile(args)}
    refusal = refuse_dirty(args)
    if refusal:
        print(f"error: {refusal}", file=sys.stderr)
        raise SystemExit(2)
    results: dict[str, Any] = {
        "machine": machine.facts(args.out),
        "options": {"repeats": args.repeats, "quick": args.quick, "only": args.only,
                    "block_command": args.block_command, "allow_dirty": args.allow_dirty},
        "complete": False,
        "parts": {},
    }
    cores = results["machine"]["usable_cores"]
    log(f"parts {', '.join(args.only)}; {args.repeats} repeat(s){'; quick' if args.quick else ''} -> {args.out}")
    for part in args.only:
        results["parts"][part] = run_part(part, args, cores)
        atomic_write_json(args.out, results)
    results["complete"] = True
    results["machine"]["load_average_at_end"] = machine.load_average()
    results["elapsed_seconds"] = elapsed()
    atomic_write_json(args.out, results)
    log(f"done in {results['elapsed_seconds']:.0f} s -> {args.out}")
    facts = results["machine"]
    print(f"{facts['cpu_model']}, {facts['usable_cores']} cores; python {facts['python']}, "
          f"numpy {facts['numpy']}, numba {facts['numba']}; {facts['git_commit'] or '?'}"
          f"{' (dirty)' if facts['git_dirty'] else ''}; {facts['date']}")
    load = facts.get("load_average_at_start")
    if load and load[0] > 0.5:
        print(f"warning: load average {load[0]:.2f} when the benchmark started; other processes share the "
              f"{facts['usable_cores']} cores and slow the figures down")
    print(format_table(results))
    return results


if __name__ == "__main__":
    main()
