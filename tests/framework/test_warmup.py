"""The evaluation warm-up compiles exactly what a run's evaluation needs, once per code version."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from framework import warmup
from framework.config import REPO_ROOT

#: Runs run.py in-process with a numba compile listener; prints the compiled functions' modules as JSON.
_LISTENING_RUN = """
import json, runpy, sys
from numba.core import event
compiled = []
class Listener(event.Listener):
    def on_start(self, e): pass
    def on_end(self, e): compiled.append(e.data["dispatcher"].py_func.__module__)
event.register("numba:compile", Listener())
sys.argv = ["run.py", *sys.argv[1:]]
try:
    runpy.run_path("run.py", run_name="__main__")
finally:
    print("COMPILED " + json.dumps(sorted(set(compiled))))
"""


def _env(cache: Path, **extra: str) -> dict[str, str]:
    return {**os.environ, "NUMBA_CACHE_DIR": str(cache), "MPLBACKEND": "Agg", **extra}


def test_after_the_warmup_a_run_compiles_none_of_the_evaluation(tmp_path: Path):
    cache = tmp_path / "numba"
    subprocess.run([sys.executable, "-m", "framework.warmup"], cwd=REPO_ROOT, env=_env(cache), check=True,
                   timeout=600)
    marks = list(cache.glob("evaluation-*.warm"))
    assert len(marks) == 1
    proc = subprocess.run([sys.executable, "-c", _LISTENING_RUN, "detector=pointrcnn", "tracker=none",
                           'dataset.scenes=["0:0-30"]', f"results_dir={tmp_path / 'results'}", "progress=false"],
                          cwd=REPO_ROOT, env=_env(cache, PERSISTBENCH_WARMUP="0"), capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    compiled = json.loads(proc.stdout.split("COMPILED ")[-1])
    assert compiled  # the fresh cache made the run compile something (else this test checks nothing) ...
    ours = [m for m in compiled if m.startswith(("framework.evaluation", "framework.geometry"))]
    assert ours == []  # ... but none of the evaluation's kernels: the warm-up compiled them with the run's types


def test_no_child_when_marked_turned_off_or_in_a_multirun(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(warmup.EvaluationWarmup, "_started", None)
    monkeypatch.setattr(warmup.subprocess, "Popen", lambda *a, **k: pytest.fail("no child expected"))
    warmup.mark_path().parent.mkdir(parents=True, exist_ok=True)
    warmup.mark_path().write_text("done")
    assert warmup.EvaluationWarmup.start().process is None  # marked: this code was warmed up already
    warmup.mark_path().unlink()
    monkeypatch.setattr(warmup.EvaluationWarmup, "_started", None)
    monkeypatch.setenv("PERSISTBENCH_WARMUP", "0")
    assert warmup.EvaluationWarmup.start().process is None
    monkeypatch.setattr(warmup.EvaluationWarmup, "_started", None)
    monkeypatch.delenv("PERSISTBENCH_WARMUP")
    monkeypatch.setattr(warmup, "_in_multirun", lambda: True)
    assert warmup.EvaluationWarmup.start().process is None
    assert not warmup.EvaluationWarmup.start().wait()


def test_one_child_per_process_and_the_mark_follows_the_code(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("PERSISTBENCH_WARMUP", raising=False)
    monkeypatch.setattr(warmup.EvaluationWarmup, "_started", None)
    monkeypatch.setattr(warmup, "_cpus", lambda: 2)
    monkeypatch.setattr(warmup, "_in_multirun", lambda: False)
    started = []

    class FakeChild:
        def __init__(self, *args, **kwargs):
            started.append(args)

        def wait(self, timeout):
            return 0

    monkeypatch.setattr(warmup.subprocess, "Popen", FakeChild)
    first = warmup.EvaluationWarmup.start()
    assert warmup.EvaluationWarmup.start() is first and len(started) == 1 and first.wait()
    pending = warmup.mark_path().with_suffix(".pending")
    assert pending.exists()
    monkeypatch.setattr(warmup.EvaluationWarmup, "_started", None)  # another process, started meanwhile
    assert warmup.EvaluationWarmup.start().process is None and len(started) == 1
    os.utime(pending, (0, 0))  # a claim left by a crashed child is taken over
    monkeypatch.setattr(warmup.EvaluationWarmup, "_started", None)
    assert warmup.EvaluationWarmup.start().process is not None and len(started) == 2
    name = warmup.mark_path().name
    monkeypatch.setattr(warmup, "_SOURCES", ("evaluation",))
    assert warmup.mark_path().name != name  # other sources, another mark
