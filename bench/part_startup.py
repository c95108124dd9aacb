"""The ``startup`` part of ``bench/run.py``: how long a user waits before anything happens.

Two figures, each the median (and min) over repeats after one warm-up that fills numba's cache:

* ``run.py --help``: wall seconds of the whole command (imports, plugin discovery, Hydra);
* ``start-up to first frame``: ``metrics.json["startup_seconds"]`` of a short run (scene 0's first
  frames, no tracking), the runner's own measure from process start to the first frame — imports,
  Hydra's config composition, plugin discovery, numba cache loads and reading the scene's inputs.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench_util import RUN_PY, _run_checked, log, summary

#: The short run whose start-up is measured: one scene's first frames, the no-tracking baseline.
STARTUP_RUN = ("detector=pointrcnn", "tracker=none", 'dataset.scenes=["0:0-20"]', "progress=false", "force=true")


def time_help(timeout: float) -> float:
    """Wall seconds of ``python run.py --help``."""
    start = time.perf_counter()
    _run_checked([sys.executable, str(RUN_PY), "--help"], timeout)
    return time.perf_counter() - start


def startup_of_run(timeout: float) -> float:
    """``startup_seconds`` of one short run in a fresh results folder."""
    with tempfile.TemporaryDirectory(prefix="pb-bench-startup-") as tmp:
        _run_checked([sys.executable, str(RUN_PY), *STARTUP_RUN, f"results_dir={tmp}"], timeout)
        found = list(Path(tmp).rglob("metrics.json"))
        if len(found) != 1:
            raise RuntimeError(f"the start-up run wrote {len(found)} metrics.json files, expected 1")
        seconds = json.loads(found[0].read_text()).get("startup_seconds")
    if seconds is None:
        raise RuntimeError("the run recorded no startup_seconds (not Linux, or /proc unreadable)")
    return float(seconds)


def bench_startup_part(args: argparse.Namespace) -> dict[str, Any]:
    """``run.py --help`` and start-up to the first frame, with numba's cache warm."""
    log("startup: warm-up run (fills numba's cache; not counted)")
    startup_of_run(args.timeout)
    helps, starts = [], []
    for repeat in range(args.repeats):
        log(f"startup: repeat {repeat + 1}/{args.repeats}")
        helps.append(time_help(args.timeout))
        starts.append(startup_of_run(args.timeout))
    return {"unit": "s (wall)", "figures": {"run.py --help": summary(helps),
                                            "start-up to first frame": summary(starts)},
            "run": " ".join(["python run.py", *STARTUP_RUN]),
            "note": "after a warm-up run (numba cache filled); start-up is metrics.json startup_seconds: "
                    "process start to the first frame"}
