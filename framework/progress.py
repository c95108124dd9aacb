"""A run's progress: one bar on a terminal ("scene 3/21 (0007)" with the frames done), plain lines in a log.

Why one bar: the runner's bar over scenes and the scene loop's bar over frames used to nest, and a
nested tqdm bar moves the cursor up (``ESC [A``) and rewrites lines with ``\\r`` — fine on a terminal,
junk in a redirected log. So a run has one :class:`RunProgress`: on a terminal a single tqdm bar
counts every frame of the run and names the scene it is in; when stderr is not a terminal (a log, a
pipe, a batch job) it writes one plain line per finished scene and nothing else, no control bytes.
``progress=false`` turns both off. While numba compiles, :class:`framework.timing.CompileNotice` puts
"compiling <kernel>" on the bar, or (plain) one line, at most once per scene, before the scene's line.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any, TextIO

from tqdm import tqdm


class PlainLines:
    """The bar's stand-in when the output is not a terminal: ``notice`` writes one compile line a scene."""

    disable = False

    def __init__(self, stream: TextIO, scene: str) -> None:
        self.stream = stream
        self.scene = scene
        self.noticed = False

    def notice(self, name: str | None) -> None:
        """A numba compilation started (``name``) or ended (None): one line at the scene's first one."""
        if name is not None and not self.noticed:
            self.noticed = True
            print(f"{self.scene}: compiling numba kernels, first run only (starting with {name}) ...",
                  file=self.stream, flush=True)


class RunProgress:
    """The progress of one run over ``scenes`` (``(sequence, first, end)`` triples).

    Iterate :meth:`scenes` in the runner and hand this object to :func:`framework.scene_loop.run_scene`
    as its ``progress``; the scene loop iterates :meth:`frames`. ``enabled=False`` shows nothing;
    ``stream`` defaults to stderr, and ``terminal`` to whether it is one.
    """

    def __init__(self, scenes: Sequence[tuple[int, int, int]], enabled: bool, stream: TextIO | None = None,
                 terminal: bool | None = None) -> None:
        self.scene_list = list(scenes)
        self.enabled = enabled
        self.stream = stream if stream is not None else sys.stderr
        if terminal is None:
            isatty = getattr(self.stream, "isatty", None)
            terminal = bool(isatty and isatty())
        self.terminal = terminal
        self.total = sum(max(end - first, 0) for _, first, end in self.scene_list)
        self.done = 0
        self.index = 0
        self.bar: Any = None
        self._plain: PlainLines | None = None
        self._start = time.perf_counter()

    def _label(self, of: str = "/") -> str:
        sequence = self.scene_list[self.index][0] if self.index < len(self.scene_list) else 0
        return f"scene {self.index + 1}{of}{len(self.scene_list)} ({sequence:04d})"

    def scenes(self) -> Iterator[tuple[int, int, int]]:
        """The scenes, one by one; the bar (or the scene's plain line) follows them, and closes at the end."""
        try:
            for index, scene in enumerate(self.scene_list):
                self.index = index
                if self.enabled and self.terminal:
                    if self.bar is None:
                        self.bar = tqdm(total=self.total, desc=self._label(), unit="frame", file=self.stream,
                                        dynamic_ncols=True)
                    else:
                        self.bar.set_description_str(self._label(), refresh=False)
                start, before = time.perf_counter(), self.done
                yield scene
                if self.enabled and not self.terminal:
                    print(f"{self._label(' of ')}: {self.done - before} frames in {time.perf_counter() - start:.1f} s "
                          f"({self.done} of {self.total} frames done)", file=self.stream, flush=True)
        finally:
            if self.bar is not None:
                self.bar.close()
                self.bar = None

    def frames(self, first: int, end: int) -> tuple[Iterable[int], Any]:
        """The frames ``first..end-1`` of the current scene, counted as they are done, and the object a
        :class:`framework.timing.CompileNotice` reports compilations to (a disabled bar when off)."""
        if not self.enabled:
            return range(first, end), _OFF
        if self.terminal:
            bar = self.bar if self.bar is not None else _OFF
            return self._counted(range(first, end), bar), bar
        self._plain = PlainLines(self.stream, self._label(" of "))
        return self._counted(range(first, end), None), self._plain

    def _counted(self, frames: range, bar: Any) -> Iterator[int]:
        for frame in frames:
            yield frame
            self.done += 1
            if bar is not None and bar is not _OFF:
                bar.update(1)


class _Off:
    """What a disabled progress hands the compile notice: nothing to say (``disable`` is true)."""

    disable = True


_OFF = _Off()


@contextmanager
def scene_progress(progress: bool | RunProgress, sequence: int, first: int, end: int) -> Iterator[RunProgress]:
    """``run_scene``'s ``progress``: the run's :class:`RunProgress`, or (``True``/``False``, a scene run on
    its own) one for this scene alone, closed when the block ends."""
    if isinstance(progress, RunProgress):
        yield progress
        return
    steps = (own := RunProgress([(sequence, first, end)], bool(progress))).scenes()
    next(steps)
    try:
        yield own
    except BaseException:
        steps.close()
        raise
    next(steps, None)
