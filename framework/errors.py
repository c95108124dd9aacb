"""The project's own error type: one line naming the file, the line and what was expected.

Every parser and every user-facing check raises :class:`InputError` instead of letting a
``ValueError`` or ``IndexError`` escape from deep inside NumPy. ``run.py`` catches it and prints
``str(error)`` alone, so a user sees one line, never a traceback.

Which error, when (issue 16, item 5):

- :class:`InputError` names a file or directory (and the line, where there is one): the fault is in data a
  user gave us.
- :class:`ConfigError` is a configuration value that cannot work; the message names the key.
- :class:`PluginError` is a fault in a detector's or a tracker's code; the message names the plugin.
- :class:`RecordError` is a record (``Boxes``, ``Detections``, ``TrackEstimates``, ...) built with
  inconsistent columns. A record does not know who built it, so whoever does re-raises it: the runner as a
  :class:`PluginError` naming the plugin, a reader as an :class:`InputError` naming the file.
- A plain ``ValueError``/``TypeError`` is a programming error in a call to a library function (wrong
  shapes passed to a geometry routine): the caller's bug, reported with a traceback on purpose.
"""

from __future__ import annotations

from pathlib import Path


class PersistBenchError(Exception):
    """Base class of every error this project raises on purpose."""


class InputError(PersistBenchError):
    """Bad input in a file: a malformed line, a missing frame, NaN, a wrong path.

    Parameters
    ----------
    path
        The file or directory at fault. Required: an error with no file to name is a
        :class:`ConfigError` (a config value), a :class:`RecordError` (a record) or a ``ValueError``.
    expected
        What was expected, phrased so that the message reads as one sentence.
    line
        1-based line number inside ``path``, when the fault is on a line.
    """

    def __init__(self, path: str | Path, expected: str, line: int | None = None) -> None:
        if path is None:
            raise TypeError("InputError names the file at fault; without one use ConfigError, RecordError or "
                            f"ValueError ({expected!r})")
        self.path = Path(path)
        self.line = line
        self.expected = expected
        super().__init__(self._format())

    def _format(self) -> str:
        where = str(self.path) if self.line is None else f"{self.path}:{self.line}"
        return f"{where}: {self.expected}".replace("\n", " ")


class RecordError(PersistBenchError, ValueError):
    """A record built with inconsistent columns (wrong shape, NaN, a probability outside [0, 1], ...).

    Why its own type: the record cannot know whether a plugin or a file reader built it, so it cannot name
    the culprit; the code that built it catches this and re-raises it as a :class:`PluginError` or an
    :class:`InputError`. It is a ``ValueError`` so that library callers can catch it as one.
    """


class ConfigError(PersistBenchError):
    """A configuration value that cannot work (unknown plugin, impossible combination)."""


class PluginError(PersistBenchError):
    """A detector or tracker broke its contract: returned the wrong type, duplicate ids, NaN, ...

    Why its own type: the fault is in a plugin's code, not in a file or a config value, so the
    message names the plugin (``tracker 'mine': frame 3: track ids are not unique``) instead of
    reading like bad input with no file. It is a :class:`PersistBenchError`, so ``run.py`` prints
    it in one line like every other error of the project.

    Parameters
    ----------
    kind
        ``"detector"``, ``"tracker"`` or ``"metric"``.
    name
        The plugin's registered name (``detector=<name>``).
    problem
        What the plugin did wrong, phrased to follow ``"<kind> '<name>': "``.
    """

    def __init__(self, kind: str, name: str, problem: str) -> None:
        self.kind = kind
        self.name = name
        self.problem = problem
        super().__init__(f"{kind} {name!r}: {problem}".replace("\n", " "))
