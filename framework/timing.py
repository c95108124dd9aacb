"""Compilation time, measured apart from run time (``compile_seconds`` vs ``tracker_fps``).

Why: numba compiles a kernel the first time it meets a new type signature, which can be in any
frame (the first frame with no detection, the first MHT branch...), so skipping the first frame
of a scene is not enough: a first run stored 63 frames/s beside 500–700 for warm runs. numba
announces every compilation as a ``numba:compile`` event; :class:`CompileClock` listens to them
and sums the wall time spent compiling (outermost events only: a kernel that compiles its
callees reports nested events). Timed sections subtract the compile time that fell inside them.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager

from numba.core import event


class CompileClock(event.Listener):
    """Seconds spent in numba compilation while installed (see :meth:`installed`)."""

    def __init__(self) -> None:
        self.seconds = 0.0
        self.compilations = 0
        self._depth = 0
        self._start = 0.0

    def on_start(self, ev: event.Event) -> None:
        if self._depth == 0:
            self._start = time.perf_counter()
        self._depth += 1

    def on_end(self, ev: event.Event) -> None:
        self._depth = max(self._depth - 1, 0)
        if self._depth == 0:
            self.seconds += time.perf_counter() - self._start
            self.compilations += 1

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
