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

    monkeypatch.setattr(bench.machine, "load_average", lambda: [0.5, 0.5, 0.5])
    monkeypatch.setitem(bench.PART_FUNCTIONS, "simulator", simulator)
    monkeypatch.setitem(bench.PART_FUNCTIONS, "block", block)
    out = tmp_path / "results.json"
    bench.main(["--only", "simulator,block", "--out", str(out)])
    results = json.loads(out.read_text())
    assert results["complete"] and results["options"]["only"] == ["simulator", "block"]
    assert results["parts"]["simulator"]["figures"]["scene 0"] == {"median": 2.0, "min": 1.0, "max": 3.0,
                                                                    "repeats": 3, "values": [3.0, 1.0, 2.0],
                                                                    "noisy": False}
    assert results["parts"]["simulator"]["load_average"] == {"start": [0.5] * 3, "end": [0.5] * 3}
    assert results["parts"]["block"]["error"] == "RuntimeError: run.py is broken"
    assert {"cpu_model", "usable_cores", "python", "numpy", "numba", "git_commit", "date"} <= set(results["machine"])
    table = capsys.readouterr().out
    assert "ERROR RuntimeError: run.py is broken" in table and "2.00" in table


def test_noisy_marks_figures_measured_under_load_above_the_cores(bench: ModuleType) -> None:
    assert not bench.machine.is_noisy([[2.0, 0, 0], None], 2) and bench.machine.is_noisy([[0.1, 0, 0], [2.1, 0, 0]], 2)
    data = {"load_average": {"start": [0.3, 0, 0], "end": [0.4, 0, 0]},
            "figures": {"quiet": {"median": 1.0}, "busy": {"median": 1.0, "load_average": {"start": [3.0, 0, 0],
                                                                                          "end": [0.1, 0, 0]}}}}
    bench.machine.mark_noisy(data, 2)
    assert data["figures"]["quiet"]["noisy"] is False and data["figures"]["busy"]["noisy"] is True
    data["load_average"]["end"] = [2.5, 0, 0]  # the part's load counts for figures without their own
    bench.machine.mark_noisy(data, 2)
    assert data["figures"]["quiet"]["noisy"] is True
    figure = {**bench.summary([100.0, 90.0]), "clean_us_per_frame": 1234.0, "noisy": True}
    table = bench.format_table({"parts": {"trackers": {"unit": "frames/s", "figures": {"pdfmht": figure}}}})
    assert "clean 1,234 µs/frame" in table and "NOISY" in table


def test_dirty_tree_refuses_the_committed_results_file(bench: ModuleType, monkeypatch: pytest.MonkeyPatch,
                                                       tmp_path: Path) -> None:
    monkeypatch.setattr(bench.machine, "_git", lambda *args: " M bench/results.json\n M framework/config.py")
    assert bench.machine.tree_is_dirty(bench.DEFAULT_OUT) is True
    assert "uncommitted" in bench.refuse_dirty(bench.parse_args([]))
    assert bench.refuse_dirty(bench.parse_args(["--allow-dirty"])) is None
    assert bench.refuse_dirty(bench.parse_args(["--out", str(tmp_path / "r.json")])) is None
    with pytest.raises(SystemExit):
        bench.main(["--only", "simulator"])  # refused before any part runs or any file is written
    monkeypatch.setattr(bench.machine, "_git", lambda *args: " M bench/results.json")
    assert bench.machine.tree_is_dirty(bench.DEFAULT_OUT) is False  # the results file itself is not code
    assert bench.machine.tree_is_dirty(None) is True


def test_tracker_figures_keep_passes_clean_figure_and_errors(bench: ModuleType) -> None:
    raw = {"numba_threads": "1",
           "pdfmht": {"frames": 4, "passes": 2, "pass_frames_per_s": [10.0, 20.0], "clean_us_per_frame": 50.0,
                      "clean_frames_per_s": 20000.0, "load_average": {"start": [1, 1, 1], "end": [1, 1, 1]}},
           "broken": {"error": "ValueError: no", "load_average": {"start": None, "end": None}}}
    out = bench.tracker_figures(raw, 2)
    assert out["frames"] == 4 and out["passes"] == 2 and set(out["figures"]) == {"pdfmht", "broken"}
    assert out["figures"]["pdfmht"]["median"] == 15.0 and out["figures"]["pdfmht"]["min"] == 10.0
    assert out["figures"]["pdfmht"]["clean_us_per_frame"] == 50.0
    assert out["figures"]["broken"]["error"] == "ValueError: no"


def _load(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"bench_{name}_test", BENCH_RUN.parent / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def test_clean_figure_is_the_per_frame_minimum_summed() -> None:
    import numpy as np

    frames = _load("tracker_frames")
    times = np.array([[1000, 5000, 3000], [4000, 2000, 3000]])  # ns; passes × frames
    figures = frames.clean_figures(times)
    assert figures["clean_us_per_frame"] == (1000 + 2000 + 3000) / 3 / 1e3  # not min of pass totals (9000)
    assert figures["pass_frames_per_s"] == [3 / 9e-6, 3 / 9e-6] and figures["passes"] == 2


def test_profile_charges_a_kernel_to_the_stage_step_called() -> None:
    profile = _load("stage_profile")
    seen = []

    def leaf() -> None:
        seen.append(profile.stage_of(sys._getframe(0), step.__code__))

    def helper() -> None:
        leaf()

    def stage() -> None:
        helper()

    def step() -> None:
        stage()
        leaf()

    step()
    stage_key = (stage.__code__.co_filename, stage.__code__.co_firstlineno, "stage")
    assert seen == [stage_key, (leaf.__code__.co_filename, leaf.__code__.co_firstlineno, "leaf")]
    seen.clear()
    leaf()  # outside step: no stage
    assert seen == [None]


def test_profile_wraps_project_dispatchers_only_while_profiling(monkeypatch: pytest.MonkeyPatch) -> None:
    import numba

    profile = _load("stage_profile")
    module = ModuleType("framework._bench_profile_probe")
    module.add_one = numba.njit(lambda x: x + 1)  # type: ignore[attr-defined]
    module.add_one(1)  # compiled before the wrappers go in, as profile_tracker does
    monkeypatch.setitem(sys.modules, module.__name__, module)
    charged = []

    def stage() -> int:
        return module.add_one(2)

    def step() -> int:
        return stage()

    with profile.timed_kernels(step.__code__, lambda *args: charged.append(args)) as n_wrapped:
        assert n_wrapped >= 1 and not profile.is_dispatcher(module.add_one)
        assert step() == 3
    assert profile.is_dispatcher(module.add_one)  # restored
    ((stage_key, name, seconds),) = charged
    assert stage_key[2] == "stage" and name == "framework._bench_profile_probe.add_one" and seconds >= 0
