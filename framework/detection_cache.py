"""A scene's detections, stored so that runs with the same detector on the same inputs compute them once.

Why: an ablation grid runs one detector under several trackers (the paper table runs VoxelJones under
PDFMHT, its two ablations and AB3DMOT, on two scene sets): the detections are the same in every run,
and with VoxelJones they cost 20 ms a frame, ten times the tracking. A detector says it may be cached
(:attr:`framework.api.Detector.cacheable`: its detections depend on its settings and the frame inputs
only, never on the tracker); VoxelJones does unless it subselects tiles from the tracker's priorities.

What decides an entry (:func:`scene_key`): the code identity, the detector's name and resolved settings,
the dataset root, the scene (sequence and frames), the seed, the lidar source of the scene, the
prediction horizon (frame inputs carry it) and the digest of every file the run had read before the
scene (the model file, labels, calibration, poses). Files read *during* the scene (lidar sweeps, the
simulated-lidar manifests) are stored with their digests; an entry is used only while each of them
still has its recorded bytes, and they are replayed into the run's input ledger, so a run served from
the cache has the same cache key and ``metrics.json["inputs"]`` as one that computed. A cached entry is
therefore what the current code and inputs would give; the detections are stored as float64 arrays and
come back bit for bit.

Concurrency: the jobs of a parallel grid that need the same scene take a file lock on its entry; the
first computes and stores, the others wait and read it.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from framework.inputs import changed_inputs, file_digest
from framework.io import atomic_path, atomic_write_json
from framework.types import Boxes, Detections

#: Bumped when the stored layout changes (old entries are then never read).
LAYOUT = 1


def scene_key(parts: dict[str, Any], files_so_far: dict[str, str | None]) -> str:
    """The entry's name: sha256 over ``parts`` (settings, scene, code, lidar source) and the digest of every
    file read before the scene (a file recorded without its bytes is digested now)."""
    files = {path: digest or file_digest(path) or "missing" for path, digest in sorted(files_so_far.items())}
    text = json.dumps({"layout": LAYOUT, "parts": parts, "files": files}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True)
class CachedScene:
    """A scene's detections, frame by frame, with what computing them read and cost."""

    batches: list[tuple[Detections, ...]]
    files: dict[str, str]  #: files read while the scene was computed → sha256
    derived: tuple[str, ...]  #: those of them PersistBench derived (the simulated-lidar manifests)
    seconds: float  #: detector seconds when computed (tile selection + detect, compilation excluded)


class DetectionCache:
    """Entries ``<folder>/<key[:2]>/<key>.npz`` (arrays) and ``.json`` (files, seconds, frames)."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)

    def _paths(self, key: str) -> tuple[Path, Path, Path]:
        base = self.folder / key[:2] / key
        return base.with_suffix(".npz"), base.with_suffix(".json"), base.with_suffix(".lock")

    @contextlib.contextmanager
    def locked(self, key: str) -> Iterator[None]:
        """Hold the entry's lock (other processes computing the same scene wait)."""
        lock = self._paths(key)[2]
        lock.parent.mkdir(parents=True, exist_ok=True)
        with open(lock, "a+b") as handle:
            fcntl.flock(handle, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(handle, fcntl.LOCK_UN)

    def load(self, key: str, n_frames: int) -> CachedScene | None:
        """The entry, or None when absent, unreadable, for another frame count, or when a file it read has
        changed since."""
        arrays_path, meta_path, _ = self._paths(key)
        try:
            meta = json.loads(meta_path.read_text())
            if meta.get("layout") != LAYOUT or meta.get("frames") != n_frames:
                return None
            if changed_inputs(meta["files"]):
                return None
            with np.load(arrays_path, allow_pickle=False) as stored:
                arrays = {name: stored[name] for name in stored.files}
            return CachedScene(_unpack(arrays, meta, n_frames), dict(meta["files"]), tuple(meta["derived"]),
                               float(meta["seconds"]))
        except (OSError, ValueError, KeyError, TypeError):
            return None

    def store(self, key: str, batches: Sequence[tuple[Detections, ...]], files: dict[str, str],
              derived: Sequence[str], seconds: float) -> None:
        """Write the entry atomically (arrays first, then the metadata that makes it visible)."""
        arrays_path, meta_path, _ = self._paths(key)
        arrays, meta = _pack(batches)
        arrays_path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(arrays_path) as tmp, open(tmp, "wb") as handle:
            np.savez(handle, **arrays)
        atomic_write_json(meta_path, {"layout": LAYOUT, "frames": len(batches), "files": files,
                                      "derived": list(derived), "seconds": seconds, **meta})


def _pack(batches: Sequence[tuple[Detections, ...]]) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Every batch of every frame as concatenated columns, cut by ``rows`` and ``batch_frame``."""
    flat = [(f, d) for f, frame in enumerate(batches) for d in frame]
    detections = [d for _, d in flat]
    sizes = [len(d.score) for d in detections]
    has_height = [d.boxes.has_height for d in detections]
    extras_keys = sorted({k for d in detections for k in d.extras})

    def column(values: list[np.ndarray], empty_shape: tuple[int, ...]) -> np.ndarray:
        return np.concatenate(values) if values else np.zeros(empty_shape)

    arrays: dict[str, np.ndarray] = {
        "batch_frame": np.array([f for f, _ in flat], np.int64),
        "rows": np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
        "has_height": np.array(has_height, bool),
        "bev": column([d.boxes.bev for d in detections], (0, 5)),
        "z": column([d.boxes.z if d.boxes.has_height else np.zeros(len(d.score)) for d in detections], (0,)),
        "half_height": column([d.boxes.half_height if d.boxes.has_height else np.zeros(len(d.score))
                               for d in detections], (0,)),
        "score": column([d.score for d in detections], (0,)),
        "probability": column([d.probability for d in detections], (0,)),
        "covariance": column([np.asarray(d.covariance) for d in detections], (0, 5, 5)),
    }
    for i, name in enumerate(extras_keys):
        present = [d for d in detections if name in d.extras]
        arrays[f"extra{i}_batches"] = np.array([name in d.extras for d in detections], bool)
        arrays[f"extra{i}"] = np.concatenate([np.asarray(d.extras[name]) for d in present])
    meta = {"sensors": [d.sensor for d in detections], "frame_numbers": [d.frame for d in detections],
            "extras": extras_keys}
    return arrays, meta


def _unpack(arrays: dict[str, np.ndarray], meta: dict[str, Any], n_frames: int) -> list[tuple[Detections, ...]]:
    rows, batch_frame, has_height = arrays["rows"], arrays["batch_frame"], arrays["has_height"]
    extras: list[tuple[str, np.ndarray, np.ndarray]] = []
    for i, name in enumerate(meta["extras"]):
        present = arrays[f"extra{i}_batches"]
        sizes = np.where(present, np.diff(rows), 0)
        extras.append((name, present, np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)))
    out: list[list[Detections]] = [[] for _ in range(n_frames)]
    for b, frame in enumerate(batch_frame.tolist()):
        lo, hi = int(rows[b]), int(rows[b + 1])
        boxes = Boxes(arrays["bev"][lo:hi], arrays["z"][lo:hi] if has_height[b] else None,
                      arrays["half_height"][lo:hi] if has_height[b] else None)
        batch_extras = {name: arrays[f"extra{i}"][offsets[b]:offsets[b + 1]]
                        for i, (name, present, offsets) in enumerate(extras) if present[b]}
        out[frame].append(Detections(int(meta["frame_numbers"][b]), boxes, arrays["score"][lo:hi],
                                     arrays["probability"][lo:hi], arrays["covariance"][lo:hi],
                                     meta["sensors"][b], batch_extras))
    return [tuple(frame) for frame in out]
