"""A run's progress: one bar on a terminal, one plain line per scene in a log, nothing with progress=false."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

from numba import njit

from framework.config import REPO_ROOT
from framework.progress import RunProgress
from framework.timing import CompileClock, CompileNotice

SCENES = [(0, 0, 5), (3, 10, 13)]


def _drive(progress: RunProgress, clock: CompileClock | None = None) -> None:
    """What the runner and the scene loop do with a progress: scenes, then each scene's frames."""
    for _, first, end in progress.scenes():
        frames, bar = progress.frames(first, end)
        notice = CompileNotice(bar)
        for _ in frames:
            notice("a_kernel")
            notice(None)


def test_plain_lines_have_no_control_bytes_and_one_line_per_scene_plus_one_compile_line() -> None:
    out = io.StringIO()
    _drive(RunProgress(SCENES, enabled=True, stream=out, terminal=False))
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue() and "\x1b" not in out.getvalue()
    assert len(lines) == 4, lines  # per scene: its first compile notice, then its line
    assert lines[0].startswith("scene 1 of 2 (0000): compiling numba kernels") and "a_kernel" in lines[0]
    assert lines[1].startswith("scene 1 of 2 (0000): 5 frames in ") and lines[1].endswith("(5 of 8 frames done)")
    assert lines[3].startswith("scene 2 of 2 (0003): 3 frames in ") and lines[3].endswith("(8 of 8 frames done)")


def test_a_terminal_gets_one_bar_over_every_frame_of_the_run() -> None:
    out = io.StringIO()
    progress = RunProgress(SCENES, enabled=True, stream=out, terminal=True)
    descriptions = []
    for _, first, end in progress.scenes():
        frames, bar = progress.frames(first, end)
        descriptions.append(bar.desc)
        assert bar.total == 8  # one bar counting the run's frames, not one per scene
        for _ in frames:
            pass
    text = out.getvalue()
    assert descriptions == ["scene 1/2 (0000)", "scene 2/2 (0003)"]
    assert "\x1b[A" not in text  # no nested bar moving the cursor up
    assert "8/8" in text and progress.done == 8 and progress.bar is None  # closed at the end


def test_progress_false_writes_nothing() -> None:
    for terminal in (True, False):
        out = io.StringIO()
        _drive(RunProgress(SCENES, enabled=False, stream=out, terminal=terminal))
        assert out.getvalue() == ""


def test_the_terminal_bar_still_says_compiling_while_numba_compiles() -> None:
    @njit  # a fresh function (no cache): calling it compiles
    def add_two(x: int) -> int:
        return x + 2

    out = io.StringIO()
    progress = RunProgress(SCENES[:1], enabled=True, stream=out, terminal=True)
    clock, seen = CompileClock(), []
    for _, first, end in progress.scenes():
        frames, bar = progress.frames(first, end)
        notice = CompileNotice(bar)
        def spy(name: str | None, notice: CompileNotice = notice, bar=bar) -> None:
            notice(name)
            seen.append(bar.desc)

        with clock.installed(), clock.observed(spy):
            for _ in frames:
                add_two(1)
    assert seen[0].startswith("scene 1/1 (0000): compiling ") and seen[1] == "scene 1/1 (0000)"


def test_a_redirected_run_log_has_no_escape_or_carriage_return_bytes(tmp_path: Path) -> None:
    log = tmp_path / "log.txt"
    with log.open("wb") as sink:
        proc = subprocess.run([sys.executable, "run.py", "tracker=none", "dataset.scenes=[0,3]",
                               f"results_dir={tmp_path / 'results'}"], cwd=REPO_ROOT, stdout=sink,
                              stderr=subprocess.STDOUT, timeout=600, env={**os.environ, "MPLBACKEND": "Agg"})
    data = log.read_bytes()
    assert proc.returncode == 0, data.decode(errors="replace")
    assert b"\x1b[" not in data and b"\r" not in data
    text = data.decode()
    assert "scene 1 of 2 (0000): 154 frames" in text and "scene 2 of 2 (0003): 144 frames" in text
