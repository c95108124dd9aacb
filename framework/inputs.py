"""The input ledger: every file a run reads, with its sha256, so a cached result knows its inputs.

Why a ledger instead of a list of expected files: a run's inputs depend on the plugins (a
third-party detector reads files PersistBench has never heard of). Every reader of the project
(:func:`framework.kitti.parsing.read_text`, :func:`framework.kitti.lidar.read_velodyne`, model
loaders) calls :func:`record_input` with the bytes it has just read, so digesting costs one
sha256 of data already in memory. A plugin that reads files some other way calls
:func:`record_input` (or :func:`record_path`) itself; it is part of the plugin API.

The runner opens a ledger around a run (:func:`recording`), stores the digests in
``metrics.json["inputs"]``, and before reporting a run as ``cached`` re-digests exactly those files
(:func:`changed_inputs`): one read per file, nothing else. Derived files that are verified on read
(the simulated-lidar cache, whose manifest holds each sweep's digest) are recorded by their
manifest with :func:`record_path`, digested when the run ends.
"""

from __future__ import annotations

import contextlib
import contextvars
import hashlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class InputLedger:
    """Files read during one run: resolved path → sha256 (or None: digest at :meth:`finish`)."""

    files: dict[str, str | None] = field(default_factory=dict)
    #: Files derived from other inputs by PersistBench itself (the simulated-lidar manifests): part of the
    #: cache key, but not "user data" (a run on embedded inputs stays embedded when it simulates).
    derived: set[str] = field(default_factory=set)
    #: Folders whose files are the run's own outputs (the runner re-reads what it wrote): not inputs.
    exclude: tuple[Path, ...] = ()

    def add(self, path: str | Path, data: bytes | None) -> None:
        """Record ``path``; ``data`` is what was read (None: digest the file when the run ends)."""
        resolved = Path(path).resolve()
        if any(resolved.is_relative_to(folder) for folder in self.exclude):
            return
        key = str(resolved)
        if data is None:
            self.files.setdefault(key, None)
        else:
            self.files[key] = hashlib.sha256(data).hexdigest()

    def digests_since(self, before: dict[str, str | None]) -> dict[str, str]:
        """Path → sha256 of the files recorded (or re-recorded with other bytes) since the snapshot ``before``
        of :attr:`files` (files recorded by path are digested now)."""
        missing = object()
        return {path: digest or file_digest(path) or "missing" for path, digest in self.files.items()
                if before.get(path, missing) != digest}

    def replay(self, files: dict[str, str], derived: list[str] | tuple[str, ...] = ()) -> None:
        """Record files read on this run's behalf by an earlier one (a detection-cache entry), with their digests."""
        for path, digest in files.items():
            self.files[path] = digest
        self.derived.update(derived)

    def finish(self) -> dict[str, str]:
        """Path → sha256 of every recorded file (files recorded by path are digested now)."""
        out = {}
        for path, digest in sorted(self.files.items()):
            out[path] = digest if digest is not None else (file_digest(path) or "missing")
        return out


_CURRENT: contextvars.ContextVar[InputLedger | None] = contextvars.ContextVar("persistbench_inputs", default=None)


def record_input(path: str | Path, data: bytes | str | None = None) -> None:
    """Tell the current run's ledger (if any) that ``path`` was read, with the bytes or text read."""
    ledger = _CURRENT.get()
    if ledger is None:
        return
    if isinstance(data, str):
        data = data.encode("utf-8")
    ledger.add(path, data)


def record_path(path: str | Path, derived: bool = False) -> None:
    """Record ``path`` to be digested when the run ends (for files that change during the run);
    ``derived`` marks a file PersistBench made from other inputs (see :attr:`InputLedger.derived`)."""
    ledger = _CURRENT.get()
    if ledger is None:
        return
    ledger.add(path, None)
    if derived:
        ledger.derived.add(str(Path(path).resolve()))


@contextlib.contextmanager
def recording(exclude: tuple[str | Path, ...] = ()) -> Iterator[InputLedger]:
    """A fresh ledger for the ``with`` block (nested blocks each get their own); files below ``exclude``
    (the run's own output folder) are not recorded."""
    ledger = InputLedger(exclude=tuple(Path(p).resolve() for p in exclude))
    token = _CURRENT.set(ledger)
    try:
        yield ledger
    finally:
        _CURRENT.reset(token)


def file_digest(path: str | Path) -> str | None:
    """sha256 of a file's bytes, or None when it cannot be read."""
    h = hashlib.sha256()
    try:
        with open(path, "rb") as handle:
            for block in iter(lambda: handle.read(1 << 20), b""):
                h.update(block)
    except OSError:
        return None
    return h.hexdigest()


def changed_inputs(files: dict[str, str]) -> list[str]:
    """The recorded files whose bytes are no longer those recorded (missing files included)."""
    return [path for path, digest in files.items() if file_digest(path) != digest]


def digest_of(files: dict[str, str]) -> str:
    """One sha256 over a ledger's path → digest map (the inputs part of a run's cache key)."""
    h = hashlib.sha256()
    for path, digest in sorted(files.items()):
        h.update(f"{path}\0{digest}\n".encode())
    return h.hexdigest()
