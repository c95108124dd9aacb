"""Where a run's lidar sweeps come from (``dataset.lidar``, :func:`source_for`).

``real`` (a KITTI download, which must be complete for every scene), ``simulated`` (the cached
stand-in, :mod:`framework.lidar.cache`), ``none``, or ``auto``, decided per sequence
(:class:`AutoLidar`): real sweeps where the download is complete for the scene, the simulator
elsewhere if something needs lidar, else none.
"""

from __future__ import annotations

import abc
import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar, Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from framework.errors import ConfigError, InputError
from framework.kitti.lidar import POINT_BYTES, read_velodyne, sweep_names, velodyne_path
from framework.lidar.cache import LidarCache
from framework.lidar.disk_need import check_disk_for
from framework.lidar.simulator import SimulatorParams

FloatArray = NDArray[np.float64]
log = logging.getLogger(__name__)

LidarKind = Literal["real", "simulated", "none"]
SceneRange = tuple[int, int, int]  #: (sequence, first frame, end frame exclusive), as from resolve_scenes

#: Provenance of real sweeps (``metrics.json["data"]["lidar"]``).
REAL_PROVENANCE = "real: KITTI velodyne sweeps"
#: Provenance without lidar.
NO_PROVENANCE = "none"


def simulated_provenance(seed: int) -> str:
    """Provenance of simulated sweeps."""
    return f"simulated [STAND-IN]: PersistBench HDL-64E simulator, seed {seed}"


class LidarSource(Protocol):
    """What the runner asks for a frame's sweep and for where the sweeps of each scene come from."""

    is_stand_in: bool  #: True if the sweeps of any selected scene are simulated

    def sweep(self, sequence: int, frame: int) -> NDArray[np.float32] | None: ...

    def kind(self, sequence: int) -> LidarKind: ...

    def is_stand_in_for(self, sequence: int) -> bool: ...

    def summary(self) -> dict[str, str]: ...


@dataclass(frozen=True)
class VelodyneCoverage:
    """Which of a scene's frames have a usable sweep in ``training/velodyne/NNNN``.

    Attributes
    ----------
    folder
        ``<root>/training/velodyne/NNNN``.
    frames
        The frames asked about.
    found
        How many of them have a non-empty ``.bin`` whose size is a multiple of 16 bytes.
    first_bad
        The first missing or unusable file (None when all are there).
    bad_reason
        What is wrong with ``first_bad`` (``"missing"`` or its size).
    """

    folder: Path
    frames: range
    found: int
    first_bad: Path | None
    bad_reason: str

    @property
    def complete(self) -> bool:
        """Every frame has a sweep."""
        return self.found == len(self.frames)

    def describe(self) -> str:
        """e.g. ``training/velodyne/0000 has 3 of 6 sweeps of frames 0–5``."""
        where = "/".join(self.folder.parts[-3:])
        if not self.folder.is_dir():
            return f"no {where} folder"
        return f"{where} has {self.found} of {len(self.frames)} sweeps of frames {_span(self.frames)}"


def _span(frames: range) -> str:
    return f"{frames.start}–{frames.stop - 1}" if len(frames) else "none"


def velodyne_coverage(root: str | Path, sequence: int, first: int, end: int) -> VelodyneCoverage:
    """Check that frames ``first .. end-1`` of ``sequence`` have sweeps under ``root`` (one directory listing,
    one stat per frame: milliseconds for a whole KITTI sequence)."""
    folder = velodyne_path(root, sequence, 0).parent
    frames = range(int(first), int(end))
    try:
        entries = {entry.name: entry for entry in os.scandir(folder)}
    except OSError:
        return VelodyneCoverage(folder, frames, 0, folder, "missing")
    found, first_bad, reason = 0, None, ""
    for frame in frames:
        name, compressed = sweep_names(frame)
        entry = entries.get(name)
        if entry is None and compressed in entries:  # an xz-compressed sweep (the embedded ones)
            name, entry = compressed, entries[compressed]
        try:
            size = entry.stat().st_size if entry is not None and entry.is_file() else None
        except OSError:
            size = None
        whole = size is not None and size > 0 and (size % POINT_BYTES == 0 or name == compressed)
        if whole:
            found += 1
        elif first_bad is None:
            first_bad = folder / name
            reason = "missing" if size is None else f"{size} bytes, not a non-empty multiple of {POINT_BYTES}"
    return VelodyneCoverage(folder, frames, found, first_bad, reason)


def require_real_sweeps(root: str | Path, scenes: Sequence[SceneRange]) -> None:
    """``dataset.lidar=real``: fail before any work unless every frame of every scene has a sweep.

    Raises
    ------
    InputError
        One line naming the missing folder, or the first missing or unusable file, of the first
        incomplete scene.
    """
    for sequence, first, end in scenes:
        cov = velodyne_coverage(root, sequence, first, end)
        if cov.complete:
            continue
        need = (f"dataset.lidar=real needs a sweep for every frame of scene {sequence} "
                f"(frames {_span(cov.frames)})")
        hint = "use dataset.lidar=auto or simulated"
        if cov.first_bad == cov.folder:
            raise InputError(cov.folder, f"{need}; 0 found — {hint}")
        raise InputError(cov.first_bad, f"{need}; {cov.found} of {len(cov.frames)} found, this one is "
                                        f"{cov.bad_reason} — {hint}")


def _sequences(scenes: Sequence[SceneRange] | None) -> list[int]:
    return sorted({int(s) for s, _, _ in scenes or ()})


class _SingleSource(abc.ABC):
    """Shared part of the sources that give every sequence the same kind of sweeps (each says its provenance)."""

    KIND: ClassVar[LidarKind]
    is_stand_in: bool

    def __init__(self, scenes: Sequence[SceneRange] | None = None) -> None:
        self.scenes = tuple((int(s), int(a), int(b)) for s, a, b in scenes or ())

    def kind(self, sequence: int) -> LidarKind:
        """The kind of sweeps of ``sequence``."""
        return self.KIND

    def is_stand_in_for(self, sequence: int) -> bool:
        """Whether the sweeps of ``sequence`` are a stand-in (simulated)."""
        return self.KIND == "simulated"

    @abc.abstractmethod
    def provenance(self) -> str:
        """What the sweeps are (``metrics.json["data"]["lidar"]``)."""

    def summary(self) -> dict[str, str]:
        """Sequence (``"0000"``) → provenance, for the scenes this source was built for."""
        return {f"{s:04d}": self.provenance() for s in _sequences(self.scenes)}


class RealLidar(_SingleSource):
    """Sweeps of a full KITTI download (``training/velodyne/NNNN/NNNNNN.bin`` under ``root``)."""

    KIND = "real"
    is_stand_in = False

    def __init__(self, root: str | Path, scenes: Sequence[SceneRange] | None = None) -> None:
        super().__init__(scenes)
        self.root = Path(root)

    def provenance(self) -> str:
        """``real: KITTI velodyne sweeps``."""
        return REAL_PROVENANCE

    def sweep(self, sequence: int, frame: int) -> NDArray[np.float32]:
        """Read one sweep; a missing file is an :class:`InputError` naming it."""
        path = velodyne_path(self.root, sequence, frame)
        if not path.is_file():
            raise InputError(path, f"velodyne sweep not found (dataset.lidar=real needs "
                                   f"{self.root}/training/velodyne/NNNN/NNNNNN.bin; use dataset.lidar=simulated "
                                   f"for the stand-in)")
        return read_velodyne(path)


class SimulatedLidar(_SingleSource):
    """Simulated, disk-cached stand-in sweeps (:class:`LidarCache`)."""

    KIND = "simulated"
    is_stand_in = True

    def __init__(self, root: str | Path, cache_dir: str | Path, params: SimulatorParams | None = None,
                 scenes: Sequence[SceneRange] | None = None) -> None:
        super().__init__(scenes)
        self.root = Path(root)
        self.cache = LidarCache(cache_dir, params)
        if scenes:  # said before any sweep is simulated (framework/lidar/disk_need.py)
            check_disk_for(self.cache.directory, [(int(s), int(a), int(b)) for s, a, b in scenes])

    def provenance(self) -> str:
        """``simulated [STAND-IN]: …, seed N``."""
        return simulated_provenance(self.cache.params.seed)

    def sweep(self, sequence: int, frame: int) -> NDArray[np.float32]:
        """Cached or freshly simulated sweep."""
        return self.cache.sweep(self.root, sequence, frame)


class NoLidar(_SingleSource):
    """No lidar: every sweep is ``None``."""

    KIND = "none"
    is_stand_in = False

    def provenance(self) -> str:
        """``none``."""
        return NO_PROVENANCE

    def sweep(self, sequence: int, frame: int) -> None:
        """Always ``None``."""
        return None


class AutoLidar:
    """``dataset.lidar=auto``, decided per sequence before any work.

    When nothing needs lidar (``needed`` false) every sequence gets none. Otherwise a sequence gets
    real sweeps only if ``training/velodyne/NNNN`` has a usable ``.bin`` for every frame of every
    selected scene of it, and simulated sweeps if not. Why per scene and complete: a partial download (one sequence
    unpacked, or a truncated archive) must neither break runs that need no lidar nor mix real and
    simulated sweeps within a scene; and the choice is recorded per scene (:meth:`summary`).

    Attributes
    ----------
    is_stand_in
        True if any selected sequence is simulated.
    kinds
        Sequence → ``"real"``, ``"simulated"`` or ``"none"``.
    """

    def __init__(self, root: str | Path, cache_dir: str | Path, params: SimulatorParams | None, needed: bool,
                 scenes: Sequence[SceneRange]) -> None:
        scenes = [(int(s), int(a), int(b)) for s, a, b in scenes]
        params = params or SimulatorParams()
        self.kinds: dict[int, LidarKind] = {}
        self._notes: dict[int, str] = {}
        for sequence in _sequences(scenes):
            if not needed:  # nothing reads lidar: no sweep is read (nor decompressed) for nothing
                self.kinds[sequence] = "none"
                self._notes[sequence] = "nothing needs lidar"
                continue
            coverages = [velodyne_coverage(root, s, a, b) for s, a, b in scenes if s == sequence]
            incomplete = [c for c in coverages if not c.complete]
            if not incomplete:
                self.kinds[sequence] = "real"
                continue
            self.kinds[sequence] = "simulated" if needed else "none"
            self._notes[sequence] = "; ".join(c.describe() for c in incomplete)
        real = [scene for scene in scenes if self.kinds[scene[0]] == "real"]
        simulated = [scene for scene in scenes if self.kinds[scene[0]] == "simulated"]
        self._real = RealLidar(root, real)
        self._simulated = SimulatedLidar(root, cache_dir, params, simulated) if simulated else None
        self._seed = params.seed
        self.is_stand_in = self._simulated is not None

    def kind(self, sequence: int) -> LidarKind:
        """The kind of sweeps of ``sequence``.

        Raises
        ------
        ValueError
            ``sequence`` is not one of the scenes this source was built for (the caller's bug: the
            runner asks only for the run's scenes).
        """
        try:
            return self.kinds[int(sequence)]
        except KeyError:
            raise ValueError(f"dataset.lidar=auto: sequence {int(sequence):04d} is not one of the run's "
                             f"scenes ({', '.join(f'{s:04d}' for s in self.kinds)})") from None

    def is_stand_in_for(self, sequence: int) -> bool:
        """Whether the sweeps of ``sequence`` are simulated."""
        return self.kind(sequence) == "simulated"

    def sweep(self, sequence: int, frame: int) -> NDArray[np.float32] | None:
        """The sweep from the source chosen for ``sequence`` (None for a sequence without lidar)."""
        kind = self.kind(sequence)
        if kind == "real":
            return self._real.sweep(sequence, frame)
        if kind == "simulated" and self._simulated is not None:
            return self._simulated.sweep(sequence, frame)
        return None

    def summary(self) -> dict[str, str]:
        """Sequence (``"0000"``) → provenance, with why a sequence is not real (e.g. ``"simulated [STAND-IN]: …,
        seed 0 (training/velodyne/0000 has 3 of 6 sweeps of frames 0–5)"``)."""
        out = {}
        for sequence, kind in self.kinds.items():
            note = self._notes.get(sequence)
            if kind == "real":
                out[f"{sequence:04d}"] = REAL_PROVENANCE
            elif kind == "simulated":
                out[f"{sequence:04d}"] = f"{simulated_provenance(self._seed)} ({note})"
            else:
                out[f"{sequence:04d}"] = f"{NO_PROVENANCE} (nothing needs lidar; {note})"
        return out


def source_for(setting: str, root: str | Path, cache_dir: str | Path, params: SimulatorParams | None = None,
               needed: bool = True, scenes: Sequence[SceneRange] | None = None) -> LidarSource:
    """The lidar source of ``dataset.lidar`` = ``setting`` (``auto``, ``real``, ``simulated`` or ``none``).

    Parameters
    ----------
    setting
        The ``dataset.lidar`` value.
    root
        The KITTI tracking tree.
    cache_dir
        Where simulated sweeps are cached (:class:`LidarCache`).
    params
        Simulator settings (default :class:`SimulatorParams`).
    needed
        Whether the detector or tracker needs lidar (``auto`` only: none instead of simulated).
    scenes
        The run's ``(sequence, first, end)`` scenes. Required for ``auto``; with ``real`` every frame of
        them must have a sweep, checked here, before any work; they also name the rows of ``summary()``.

    Raises
    ------
    ConfigError
        An unknown setting (the message names ``dataset.lidar``).
    InputError
        ``real`` with a scene whose sweeps are not all there (one line naming the folder or the first
        missing file).
    ValueError
        ``auto`` without ``scenes`` (a programming error).
    """
    if setting == "real":
        if scenes is not None:
            require_real_sweeps(root, scenes)
        return RealLidar(root, scenes)
    if setting == "simulated":
        return SimulatedLidar(root, cache_dir, params, scenes)
    if setting == "none":
        return NoLidar(scenes)
    if setting == "auto":
        if scenes is None:
            raise ValueError("source_for('auto', ...) needs the run's scenes")
        return AutoLidar(root, cache_dir, params, needed, scenes)
    raise ConfigError(f"dataset.lidar: expected auto, real, simulated or none, got {setting!r}")
