"""``startup_seconds``: process start to the first frame, paid by the first run of a process only."""

from __future__ import annotations

import subprocess
import sys

import pytest

from framework.timing import StartupClock, seconds_since_process_start


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the process start time is read from Linux /proc")
def test_seconds_since_process_start_counts_the_interpreter_start():
    code = ("import time; time.sleep(0.5); from framework.timing import seconds_since_process_start as s; "
            "print(s())")
    seconds = float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                   check=True).stdout)
    assert 0.5 <= seconds < 30.0  # the sleep and the imports, at /proc's 10 ms resolution


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the process start time is read from Linux /proc")
def test_only_the_first_run_of_a_process_gets_the_figure(monkeypatch):
    monkeypatch.setattr(StartupClock, "_marked", False)
    monkeypatch.setattr(StartupClock, "_seconds", None)
    StartupClock.mark_first_frame()
    first = StartupClock.take()
    StartupClock.mark_first_frame()  # a later run's first frame
    assert isinstance(first, float) and 0 < first <= seconds_since_process_start()
    assert StartupClock.take() is None
