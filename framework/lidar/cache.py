"""The disk cache of simulated sweeps, verified against a manifest on every read.

Why a disk cache: a sweep costs tens of milliseconds but a paper run touches a few thousand frames
per configuration; the cache stores the same ``.bin`` format as a KITTI download under
``<cache_dir>/<settings hash>-<code digest>/NNNN/NNNNNN.bin`` so a rerun reads instead of simulating.

Why the sweeps can be trusted (see :class:`LidarCache`):

* the directory name changes with every simulator setting (:meth:`SimulatorParams.settings_hash`)
  *and* with the simulator's source code (:func:`framework.lidar.simulator.simulator_code_digest`),
  so neither a changed constant nor a changed kernel reuses stale sweeps;
* every sequence directory holds a manifest (``NNNN/manifest.jsonl``) with each sweep's sha256 and
  byte size and the digest of the label/calib/pose files it was simulated from; a sweep is hashed
  when read and used only if it matches its entry, otherwise it is re-simulated with a one-line
  warning (a truncated file, another frame's sweep, a sweep with no entry);
* the manifests are what a run's input ledger records (:func:`framework.inputs.record_path`), so a
  cached run result notices when the sweeps it used change.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from framework.errors import InputError
from framework.inputs import record_path
from framework.io import atomic_path
from framework.kitti.layout import KittiTrackingRoot
from framework.kitti.lidar import read_velodyne
from framework.kitti.poses import ego_poses_path
from framework.lidar.simulator import SimulatorParams, simulate_tracking_frame

try:  # POSIX: serialise manifest updates of concurrent workers (without it the worst case is re-simulating)
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

FloatArray = NDArray[np.float64]
log = logging.getLogger(__name__)


MANIFEST_NAME = "manifest.jsonl"

_HEX = frozenset("0123456789abcdef")
Entry = tuple[str, int]  #: (sha256 hex digest, byte size) of one cached sweep


def _inputs_digest(root: Path, sequence: int) -> str:
    tree = KittiTrackingRoot(root)
    h = hashlib.sha256()
    for path in (tree.label_path(sequence), tree.calib_path(sequence), ego_poses_path(root, sequence)):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def _is_digest(value: object) -> bool:
    return isinstance(value, str) and len(value) == 64 and set(value) <= _HEX


def _parse_entry(line: bytes) -> tuple[str, str, Entry] | None:
    """``(inputs digest, "NNNNNN", entry)`` of one manifest line, or None if the line is not a valid entry."""
    try:
        data = json.loads(line)
    except ValueError:
        return None
    if not isinstance(data, dict):
        return None
    frame, size, digest, inputs = data.get("frame"), data.get("bytes"), data.get("sha256"), data.get("inputs")
    if (isinstance(frame, int) and not isinstance(frame, bool) and frame >= 0 and isinstance(size, int)
            and not isinstance(size, bool) and size > 0 and _is_digest(digest) and _is_digest(inputs)):
        return inputs, f"{frame:06d}", (digest, size)
    return None


@contextlib.contextmanager
def _manifest_lock(manifest: Path) -> Iterator[None]:
    """Exclusive lock of one manifest's appends (a lock file beside it; none without ``fcntl``)."""
    if fcntl is None:  # pragma: no cover - Windows: single small appends, at worst a lost entry
        yield
        return
    with open(manifest.with_name(f".{manifest.name}.lock"), "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _append_entry(manifest: Path, line: bytes) -> None:
    """Append one entry line under the lock.

    A last line without its newline can only be left by a writer that died mid-append (writers hold
    the lock for the whole ``write``, and readers use complete lines only), so it is cut off first.
    """
    with _manifest_lock(manifest), open(manifest, "ab+") as handle:
        end = handle.seek(0, os.SEEK_END)
        if end:
            start = max(0, end - 4096)  # an entry line is ~190 bytes
            handle.seek(start)
            tail = handle.read()
            if not tail.endswith(b"\n"):
                cut = tail.rfind(b"\n")
                if cut >= 0 or start == 0:
                    handle.truncate(start + cut + 1)
                else:  # pragma: no cover - a torn "line" longer than the tail: close it off instead
                    line = b"\n" + line
        handle.write(line)


@dataclass
class _Manifest:
    """What this process knows of one sequence's manifest (read incrementally: the file only grows)."""

    path: Path
    inputs: str  #: digest of the label/calib/pose files this process's sweeps come from
    frames: dict[str, Entry] = field(default_factory=dict)  #: entries for ``inputs``, last one per frame wins
    stale: set[str] = field(default_factory=set)  #: frames with entries for other inputs only
    offset: int = 0  #: bytes of the file consumed (up to the last complete line)
    inode: int | None = None
    bad_lines: int = 0

    def refresh(self) -> bool:
        """Read the lines appended since the last call; True if there were any."""
        try:
            st = self.path.stat()
        except OSError:
            return False
        if st.st_ino != self.inode or st.st_size < self.offset:  # replaced: read it again from the start
            self.frames, self.stale, self.offset, self.inode, self.bad_lines = {}, set(), 0, st.st_ino, 0
        if st.st_size == self.offset:
            return False
        try:
            with open(self.path, "rb") as handle:
                handle.seek(self.offset)
                chunk = handle.read()
        except OSError:
            return False
        complete = chunk[:chunk.rfind(b"\n") + 1]  # a line still being written is read next time
        self.offset += len(complete)
        bad = 0
        for line in complete.splitlines():
            if not line.strip():
                continue
            parsed = _parse_entry(line)
            if parsed is None:
                bad += 1
            elif parsed[0] == self.inputs:
                self.frames[parsed[1]] = parsed[2]
                self.stale.discard(parsed[1])
            elif parsed[1] not in self.frames:
                self.stale.add(parsed[1])
        if bad:
            self.bad_lines += bad
            log.warning("lidar cache: %s has %d unreadable line(s); they vouch for no sweep", self.path, bad)
        return bool(complete)


class LidarCache:
    """Simulated sweeps on disk: ``<cache_dir>/<settings hash>-<code digest>/NNNN/NNNNNN.bin`` (KITTI format).

    Each sequence directory has a manifest, ``NNNN/manifest.jsonl``, one JSON line per simulated sweep::

        {"bytes": 812345, "frame": 3, "inputs": "<sha256 of the label, calib, pose files>", "sha256": "<of the .bin>"}

    Reading a sweep: its size is compared with its entry, then it is read once
    (:func:`~framework.kitti.lidar.read_velodyne` with ``record=False``) and the sha256 of exactly the
    points returned is compared with the entry (~1.5 ms per 0.8 MB sweep, against ~35 ms to simulate
    it). A sweep with no entry for the current inputs, another size or another digest (truncated,
    another frame's sweep copied over it, edited) is never used: it is re-simulated with one warning
    line. Entries for other input files (another tree with the same sequence number) vouch for
    nothing: those sweeps are re-simulated quietly (one info line).

    Why an append-only manifest with one line per sweep, written right after its sweep: each new
    sweep costs one small locked append (tens of microseconds), never a rewrite of the whole file
    (which would make simulating an 800-frame scene quadratic); an entry is on disk, and visible to a
    second worker simulating the same scene, the moment its sweep is, so no in-memory entries wait
    for a flush that a crash, a killed joblib worker or a forgotten call would skip (and the other
    worker would have re-simulated with a false alarm); and a run's input ledger records one file
    per sequence (:func:`framework.inputs.record_path`). One digest file per sweep would double the
    file count and leave no per-sequence file to record.

    Why two processes (joblib workers) may share a cache: sweeps are written atomically
    (:func:`framework.io.atomic_path`, unique temporary names, :func:`os.replace`); an entry is
    appended with one ``write`` under an exclusive lock on ``.manifest.jsonl.lock``, after its sweep
    is in place; a reader uses complete lines only and ignores malformed ones (a crash mid-append
    leaves one torn line, which the next append cuts off). Every line carries its inputs digest, so it
    is a self-contained claim "simulating this frame from these inputs gave these bytes", appended
    only by a process that simulated it. As the simulator is deterministic, every such claim is
    true whoever wrote it: a race can at worst re-simulate a sweep, never let a wrong one pass.
    Re-simulated sweeps append a new line (the last one of a frame wins); the file is never
    compacted, as it grows by ~190 bytes per simulated sweep.

    Attributes
    ----------
    directory
        ``<cache_dir>/<settings hash>-<code digest>`` (:meth:`SimulatorParams.cache_key`).
    simulated
        Number of sweeps this object had to simulate (cache misses and rejected sweeps); tests use it.
    rejected
        Number of cached sweeps that did not match their manifest (each re-simulated).
    """

    def __init__(self, cache_dir: str | Path, params: SimulatorParams | None = None) -> None:
        self.params = params or SimulatorParams()
        self.directory = Path(cache_dir) / self.params.cache_key()
        self.simulated = 0
        self.rejected = 0
        self._manifests: dict[tuple[str, int], _Manifest] = {}

    def path(self, sequence: int, frame: int) -> Path:
        """Cache file of one tracking frame."""
        return self.directory / f"{sequence:04d}" / f"{frame:06d}.bin"

    def manifest_path(self, sequence: int) -> Path:
        """Manifest of one sequence directory."""
        return self.directory / f"{sequence:04d}" / MANIFEST_NAME

    def sweep(self, root: str | Path, sequence: int, frame: int) -> NDArray[np.float32]:
        """The cached sweep of ``sequence``/``frame`` under ``root`` if it matches its manifest entry, else
        simulated, stored and entered in the manifest."""
        root = Path(root).resolve()
        sequence, frame = int(sequence), int(frame)
        manifest = self._manifest(root, sequence)
        record_path(manifest.path, derived=True)
        path = self.path(sequence, frame)
        points = self._verified(manifest, path, f"{frame:06d}")
        if points is not None:
            return points
        points = simulate_tracking_frame(root, sequence, frame, self.params)
        self.simulated += 1
        data = points.astype("<f4").tobytes()
        digest = hashlib.sha256(data).hexdigest()
        line = json.dumps({"bytes": len(data), "frame": frame, "inputs": manifest.inputs, "sha256": digest},
                          sort_keys=True) + "\n"
        # The entry goes in before the sweep is moved into place: a reader (another worker) then never finds
        # a sweep without its entry; an entry without its sweep (a crash in between) is an ordinary miss.
        with atomic_path(path) as tmp:
            tmp.write_bytes(data)
            _append_entry(manifest.path, line.encode())
        manifest.frames[f"{frame:06d}"] = (digest, len(data))
        return points

    def _manifest(self, root: Path, sequence: int) -> _Manifest:
        key = (str(root), sequence)
        manifest = self._manifests.get(key)
        if manifest is None:
            manifest = _Manifest(self.manifest_path(sequence), _inputs_digest(root, sequence))
            manifest.refresh()
            if manifest.stale:
                log.info("lidar cache: %s holds sweeps simulated from other label/calib/pose files; "
                         "re-simulating them", manifest.path.parent)
            self._manifests[key] = manifest
        return manifest

    def _verified(self, manifest: _Manifest, path: Path, frame: str) -> NDArray[np.float32] | None:
        """The cached sweep if it matches its manifest entry; None on a miss or a mismatch (warned)."""
        try:
            size = path.stat().st_size
        except OSError:
            return None  # not cached yet
        entry = manifest.frames.get(frame)
        if (entry is None or entry[1] != size) and manifest.refresh():  # another worker may have added it
            entry = manifest.frames.get(frame)
        if entry is None:
            return self._reject(manifest, path, frame, "no entry", warn=frame not in manifest.stale)
        if entry[1] != size:
            return self._reject(manifest, path, frame, "size")
        try:
            points = read_velodyne(path, record=False)
        except InputError:
            return self._reject(manifest, path, frame, "size")  # vanished, or no longer a whole sweep
        digest = hashlib.sha256(np.ascontiguousarray(points, dtype="<f4")).hexdigest()
        if digest != entry[0] and manifest.refresh():
            entry = manifest.frames.get(frame, entry)
        if digest != entry[0]:
            return self._reject(manifest, path, frame, "digest")
        return points

    def _reject(self, manifest: _Manifest, path: Path, frame: str, why: str, warn: bool = True) -> None:
        self.rejected += 1
        manifest.frames.pop(frame, None)
        if warn:
            log.warning("lidar cache: %s does not match its manifest (%s); re-simulating", path, why)
        return None



#: Provenance of real sweeps (``metrics.json["data"]["lidar"]``).
