"""bench/run.py's command line and bookkeeping, without running any benchmark (fast).

The parts themselves take minutes; what must not break silently is the option handling, the
command lines handed to run.py, and that one failing part leaves the others' figures in the JSON.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
from pathlib import Path
from types import ModuleType

import pytest

BENCH_RUN = Path(__file__).resolve().parents[1] / "bench" / "run.py"


@pytest.fixture(scope="module")
def bench() -> ModuleType:
    """bench/run.py loaded under another name (``run`` is the project's own run.py)."""
    spec = importlib.util.spec_from_file_location("bench_run", BENCH_RUN)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_defaults_and_quick(bench: ModuleType) -> None:
    args = bench.parse_args([])
    assert args.repeats == 3 and not args.quick and args.only == list(bench.PARTS)
    assert args.out == BENCH_RUN.parent / "results.json"
    assert bench.parse_args(["--quick"]).repeats == 1
    assert bench.parse_args(["--quick", "--repeats", "2"]).repeats == 2


def test_only_keeps_canonical_order_and_rejects_unknown(bench: ModuleType, capsys: pytest.CaptureFixture) -> None:
    assert bench.parse_args(["--only", "block,trackers"]).only == ["trackers", "block"]
    for bad in ("trackers,nope", ""):
        with pytest.raises(SystemExit):
            bench.parse_args(["--only", bad])
    assert "choose from trackers" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        bench.parse_args(["--repeats", "0"])


def test_block_command_lines(bench: ModuleType) -> None:
    tmp = Path("/tmp/with space")
    argv = bench.block_command_argv(bench.DEFAULT_BLOCK_COMMAND, 2, tmp, quick=False)
    assert argv[0] == sys.executable and argv[1] == "run.py"
    assert "+row=glob(pointrcnn-*)" in argv and "hydra.launcher.n_jobs=2" in argv
    assert f"results_dir={tmp}" in argv  # one argument despite the space
    assert bench.block_command_argv(bench.DEFAULT_BLOCK_COMMAND, 1, tmp, quick=True)[-1].startswith("dataset.scenes=")
    runs = [bench.fallback_run_argv(o, tmp, force=False, quick=False) for o in bench.BLOCK_RUNS]
    assert len(runs) == 4 and all("detector=pointrcnn" in r and f"results_dir={tmp}" in r for r in runs)
    assert not any("force=true" in r for r in runs)
    assert "force=true" in bench.fallback_run_argv(bench.BLOCK_RUNS[0], tmp, force=True, quick=False)
    assert {" ".join(r[3:-1]) for r in runs} == {"tracker=pdfmht", "tracker=pdfmht tracker.detectability=false",
                                                "tracker=pdfmht tracker.genuity=false", "tracker=ab3dmot"}


def test_a_failing_part_keeps_the_others(bench: ModuleType, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                         capsys: pytest.CaptureFixture) -> None:
    def simulator(args: argparse.Namespace) -> dict:
        return {"unit": "sweeps/s", "figures": {"scene 0": bench.summary([3.0, 1.0, 2.0])}}

    def block(args: argparse.Namespace) -> dict:
        raise RuntimeError("run.py is broken")

    monkeypatch.setitem(bench.PART_FUNCTIONS, "simulator", simulator)
    monkeypatch.setitem(bench.PART_FUNCTIONS, "block", block)
    out = tmp_path / "results.json"
    bench.main(["--only", "simulator,block", "--out", str(out)])
    results = json.loads(out.read_text())
    assert results["complete"] and results["options"]["only"] == ["simulator", "block"]
    assert results["parts"]["simulator"]["figures"]["scene 0"] == {"median": 2.0, "min": 1.0, "max": 3.0,
                                                                    "repeats": 3, "values": [3.0, 1.0, 2.0]}
    assert results["parts"]["block"]["error"] == "RuntimeError: run.py is broken"
    assert {"cpu_model", "usable_cores", "python", "numpy", "numba", "git_commit", "date"} <= set(results["machine"])
    table = capsys.readouterr().out
    assert "ERROR RuntimeError: run.py is broken" in table and "2.00" in table
