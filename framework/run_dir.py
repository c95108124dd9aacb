"""A run directory that never mixes two runs: write into a staging folder, then swap.

Why: a run that failed half-way used to leave new ``estimates/`` beside the previous run's
``metrics.json``, so the next run printed the old MOTA as ``cached`` while re-scoring the folder
gave another number. Now a run writes every result file into ``<run dir>/.staging-<pid>/``;
only when everything is written does :meth:`StagedRun.commit` swap it in:

1. remove ``metrics.json`` — from here on, the directory holds no result;
2. move each staged file or folder into place (the previous one is moved aside, then deleted);
3. move ``metrics.json`` in last (an atomic rename).

A crash before step 1 leaves the previous complete result untouched; a crash during step 2
leaves no ``metrics.json``, so nothing can be taken for a result and the next run redoes it.
Staging folders of dead processes are removed when the next run starts.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

METRICS = "metrics.json"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class StagedRun:
    """The staging folder of one run of ``output_dir`` (see the module docstring)."""

    def __init__(self, output_dir: str | Path) -> None:
        self.output_dir = Path(output_dir)
        self.path = self.output_dir / f".staging-{os.getpid()}"

    def open(self) -> Path:
        """Create an empty staging folder (removing stale ones of dead processes) and return it."""
        self.output_dir.mkdir(parents=True, exist_ok=True)
        for stale in self.output_dir.glob(".staging-*"):
            suffix = stale.name.removeprefix(".staging-")
            if stale == self.path or not suffix.isdigit() or not _alive(int(suffix)):
                shutil.rmtree(stale, ignore_errors=True)
        self.path.mkdir()
        return self.path

    def commit(self) -> None:
        """Swap the staged results in, ``metrics.json`` last (the staging folder must hold one)."""
        if not (self.path / METRICS).is_file():
            raise FileNotFoundError(self.path / METRICS)
        (self.output_dir / METRICS).unlink(missing_ok=True)
        aside = self.path / ".previous"
        aside.mkdir()
        for item in sorted(self.path.iterdir()):
            if item.name in (METRICS, aside.name):
                continue
            target = self.output_dir / item.name
            if target.exists() or target.is_symlink():
                os.replace(target, aside / item.name)
            os.replace(item, target)
        os.replace(self.path / METRICS, self.output_dir / METRICS)
        shutil.rmtree(self.path, ignore_errors=True)

    def discard(self) -> None:
        """Remove the staging folder (after a failure: the previous result stays as it was)."""
        shutil.rmtree(self.path, ignore_errors=True)
