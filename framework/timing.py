"""Compilation time, measured apart from run time (``compile_seconds`` vs ``tracker_fps``).

Why: numba compiles a kernel the first time it meets a new type signature, which can be in any
frame (the first frame with no detection, the first MHT branch...), so skipping the first frame
of a scene is not enough: a first run stored 63 frames/s beside 500–700 for warm runs. numba
announces every compilation as a ``numba:compile`` event; :class:`CompileClock` listens to them
and sums the wall time spent compiling (outermost events only: a kernel that compiles its
callees reports nested events). Timed sections subtract the compile time that fell inside them.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from numba.core import event


class CompileClock(event.Listener):
    """Seconds spent in numba compilation while installed (see :meth:`installed`)."""

    def __init__(self) -> None:
        self.seconds = 0.0
        self.compilations = 0
        self._depth = 0
        self._start = 0.0
        #: Called with the function's name when an outermost compilation starts, and with None when it ends
        #: (the progress bar says "compiling ..." meanwhile instead of a per-frame ETA).
        self.observers: list[Callable[[str | None], None]] = []

    def on_start(self, ev: event.Event) -> None:
        if self._depth == 0:
            self._start = time.perf_counter()
            name = getattr(getattr(ev.data.get("dispatcher"), "py_func", None), "__qualname__", "a kernel")
            for observer in self.observers:
                observer(name)
        self._depth += 1

    def on_end(self, ev: event.Event) -> None:
        self._depth = max(self._depth - 1, 0)
        if self._depth == 0:
            self.seconds += time.perf_counter() - self._start
            self.compilations += 1
            for observer in self.observers:
                observer(None)

    @contextmanager
    def observed(self, observer: Callable[[str | None], None]) -> Iterator[None]:
        """Call ``observer`` at each outermost compilation's start (its name) and end (None) in the block."""
        self.observers.append(observer)
        try:
            yield
        finally:
            self.observers.remove(observer)

    @contextmanager
    def installed(self) -> Iterator[CompileClock]:
        """Listen to ``numba:compile`` events for the ``with`` block."""
        with event.install_listener("numba:compile", self):
            yield self


class Stopwatch:
    """Accumulates wall time of timed sections minus the compilation that happened inside them."""

    def __init__(self, clock: CompileClock) -> None:
        self.clock = clock
        self.seconds = 0.0
        self.compile_seconds = 0.0

    @contextmanager
    def timing(self, counted: bool = True) -> Iterator[None]:
        """Time the block; ``counted=False`` still measures its compilation but adds no run time."""
        compiled = self.clock.seconds
        start = time.perf_counter()
        try:
            yield
        finally:
            elapsed = time.perf_counter() - start
            compiling = self.clock.seconds - compiled
            self.compile_seconds += compiling
            if counted:
                self.seconds += max(elapsed - compiling, 0.0)


class CompileNotice:
    """A tqdm bar's words while numba compiles: "compiling <kernel> ..." and no ETA, then the bar as it was.

    Why: the first run on a machine compiles kernels inside the first frames, so a per-frame ETA would
    promise hours; after the compilation the bar's timer restarts (``unpause``), so the compile pause
    does not spoil the rate either.
    """

    PAUSED_FORMAT = "{desc} {n_fmt}/{total_fmt} [{elapsed}]"

    def __init__(self, bar: object) -> None:
        self.bar = bar
        self.description = getattr(bar, "desc", "")
        self.format = getattr(bar, "bar_format", None)

    def __call__(self, name: str | None) -> None:
        bar = self.bar
        if getattr(bar, "disable", True):
            return
        if hasattr(bar, "notice"):  # plain log lines (framework.progress.PlainLines): no bar to rewrite
            bar.notice(name)
            return
        if name is not None:
            bar.bar_format = self.PAUSED_FORMAT
            bar.set_description_str(f"{self.description}: compiling {name} (numba, first run only)", refresh=True)
        else:
            bar.bar_format = self.format
            bar.set_description_str(self.description, refresh=False)
            bar.unpause()


def seconds_since_process_start() -> float | None:
    """Wall seconds since this process started, from Linux's ``/proc`` (10 ms ticks); None elsewhere.

    Why not a clock started by ``run.py``: the interpreter's own start-up and the imports before
    ``run.py``'s first line are part of what a user waits for.
    """
    try:
        after_name = Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()
        start_ticks = int(after_name[19])  # field 22, starttime; fields after the name start at field 3
        return time.clock_gettime(time.CLOCK_BOOTTIME) - start_ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, AttributeError):
        return None


class StartupClock:
    """Seconds from process start to the first frame of the first run in this process.

    The first run of a process pays the imports, Hydra's config composition, plugin discovery and
    numba's cache loads; later runs of a multirun in the same worker process do not, so their figure
    is None (``metrics.json["startup_seconds"]`` is null) rather than a misleading small number.
    """

    _seconds: float | None = None
    _marked = False

    @classmethod
    def mark_first_frame(cls) -> None:
        """Note the time of the process's first frame (later calls do nothing)."""
        if not cls._marked:
            cls._marked = True
            cls._seconds = seconds_since_process_start()

    @classmethod
    def take(cls) -> float | None:
        """The start-up seconds, once: the run that paid them gets the figure, later runs get None."""
        seconds, cls._seconds = cls._seconds, None
        return seconds
