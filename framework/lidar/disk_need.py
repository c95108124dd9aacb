"""Before simulating: how much the lidar cache will write, said up front, and refused when the disk cannot take it.

Why: the first VoxelJones or fusion run over the simulated scenes writes one sweep per frame into the
cache — about 6 GB for scenes 1–20 — and a user should hear that before it starts, not find a full disk
ten minutes later. A sweep is about :data:`SWEEP_BYTES` (the mean of the 7,670 sweeps of scenes 1–20
with the default settings: 5.93 GB); the cache's own sweeps give the mean when it holds some.
"""

from __future__ import annotations

import logging
import os
import shutil
from collections.abc import Sequence
from pathlib import Path

from framework.errors import ConfigError

log = logging.getLogger(__name__)

#: Bytes of one simulated sweep, the mean of scenes 1–20 at the default settings (5,926,423,263 / 7,670).
SWEEP_BYTES = 772_677
#: Below this the warning is not worth a line.
WARN_BYTES = 500 * 2**20
#: Space left free on the disk after the cache is written.
MARGIN_BYTES = 1 * 2**30


def missing_sweeps(directory: Path, scenes: Sequence[tuple[int, int, int]]) -> tuple[int, int, int]:
    """(sweeps the scenes need that ``directory`` lacks, sweeps it holds, their total bytes)."""
    missing = held = held_bytes = 0
    for sequence in sorted({s for s, _, _ in scenes}):
        folder = directory / f"{sequence:04d}"
        try:
            present = {entry.name: entry for entry in os.scandir(folder) if entry.name.endswith(".bin")}
        except OSError:
            present = {}
        held += len(present)
        held_bytes += sum(entry.stat().st_size for entry in present.values())
        frames = {f for s, first, end in scenes if s == sequence for f in range(first, end)}
        missing += sum(f"{frame:06d}.bin" not in present for frame in frames)
    return missing, held, held_bytes


def check_disk_for(directory: Path, scenes: Sequence[tuple[int, int, int]]) -> int:
    """Warn before writing more than :data:`WARN_BYTES`; raise :class:`ConfigError` when the disk lacks room.

    Returns the estimated bytes to write.
    """
    missing, held, held_bytes = missing_sweeps(directory, scenes)
    if not missing:
        return 0
    need = missing * (held_bytes // held if held else SWEEP_BYTES)
    existing = directory
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    free = shutil.disk_usage(existing).free
    gb = 2**30
    if need + MARGIN_BYTES > free:
        raise ConfigError(f"dataset.lidar_cache={directory.parent}: simulating {missing} sweeps needs about "
                          f"{need / gb:.1f} GB and {free / gb:.1f} GB are free; point dataset.lidar_cache at a "
                          "disk with room, or run fewer scenes")
    if need >= WARN_BYTES:
        log.warning("lidar cache: simulating %d sweeps writes about %.1f GB into %s (%.1f GB free); once — later "
                    "runs read them", missing, need / gb, directory, free / gb)
    return need
