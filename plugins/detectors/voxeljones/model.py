"""Load and validate a VoxelJones model file (BT630 format, SPEC §4.2) into a :class:`Cascade`.

Why validation here: the cascade kernels index the integral volume with offsets precomputed from
the split boxes, without bounds checks (they run ~10⁶ box queries per frame). A box outside the
48 × 32 × 20 anchor range would read outside the volume, so a malformed file must fail on load
with one line naming it, never as a wrong detection or a segfault later.

Format: ``splits`` (T, 8, 6) integer — per tree the 7 internal nodes of a depth-3 tree in heap
order (row 7 unused), each a half-open voxel box ``(u_lo, v_lo, z_lo, u_hi, v_hi, z_hi)`` in the
anchor frame; ``leaves`` (T, 9) float — 8 leaf values and the cascade rejection threshold. Trees
``0 .. n_coarse-1`` are the coarse stage (10 for BT630); an optional integer ``n_coarse`` key
overrides it for retrained models. A box with lo == hi on some axis is empty (counts nothing,
always "absent"); training writes such boxes for nodes with too few samples (SPEC §4.4).

**Point frame.** A cascade only knows the points it was trained on, so each model says in which
frame its input points must be (:attr:`Cascade.point_frame`): an optional string key
``point_frame`` in the npz (``"rectified"`` or ``"unrectified"``); without it the authors' BT630
(recognised by the digest of its arrays, :data:`BT630_DIGEST`) is ``"unrectified"`` — the authors
built their points with ``Tr_velo_to_cam`` alone — and any other model ``"rectified"`` (what
:mod:`.training` trains on, :func:`framework.lidar.points.velodyne_to_bev`). Why it matters and the
evidence: :func:`plugins.detectors.voxeljones.detector.to_label_frame`.
"""

from __future__ import annotations

import hashlib
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from framework.api import InputError, record_input

#: Anchor box extent in voxels: u (forward, 6 m), v (left, 4 m), z (height, 2.5 m).
ANCHOR_U, ANCHOR_V, ANCHOR_Z = 48, 32, 20
#: Local grid around a tile centre (9 m at 0.125 m) and its integral volume.
GRID_XY, GRID_Z = 72, 20
G_XY, G_Z = GRID_XY + 1, GRID_Z + 1
#: Coarse stage length of BT630 (SPEC §4.2: trees 0–9 coarse, 10–29 fine).
DEFAULT_N_COARSE = 10
#: Internal nodes of a depth-3 tree.
N_NODES = 7

MODEL_DIR = Path(__file__).resolve().parents[3] / "data" / "voxeljones"
#: Model names → files under ``data/voxeljones`` (``detector.model=bt630``).
MODEL_NAMES = {"bt630": "BT630.npz"}
#: Point frames a model may declare: rectified camera (R0_rect · Tr_velo_to_cam) or unrectified
#: (Tr_velo_to_cam alone), each followed by the camera → BEV axis change.
POINT_FRAMES = ("rectified", "unrectified")
#: SHA-256 of the authors' BT630 arrays (``splits`` as little-endian int64, then ``leaves`` as
#: little-endian float64): such a model, without a ``point_frame`` key, wants unrectified points.
BT630_DIGEST = "868425a020105875dad5e28b9171d89694e45044f79bfbcf06be2f0223770803"


@dataclass(frozen=True)
class Cascade:
    """A validated VoxelJones model with its boxes remapped for the four directions.

    Attributes
    ----------
    path
        The file it came from (for messages and provenance).
    boxes
        ``(T, 7, 6)`` int64 anchor-frame boxes as in the file.
    leaves
        ``(T, 8)`` float64 leaf values (log-odds contributions, intercept folded in).
    thresholds
        ``(T,)`` float64: reject after tree t when the cumulative score is below ``thresholds[t]``.
    n_coarse
        Number of coarse-stage trees.
    point_frame
        ``"rectified"`` or ``"unrectified"``: the frame its input points must be in (module docstring).
    grid_boxes
        ``(4, T, 7, 6)`` int64 per direction, tree and node: the remapped box
        ``(x_lo, y_lo, z_lo, x_hi, y_hi, z_hi)`` in local-grid voxels relative to the anchor
        origin (:func:`remap_boxes`). The authors precompute flat offsets into a full integral
        volume instead; our volume has compressed axes (:mod:`.voxels`), so the bounds are ranked
        at query time.
    """

    path: Path
    boxes: NDArray[np.int64]
    leaves: NDArray[np.float64]
    thresholds: NDArray[np.float64]
    n_coarse: int
    grid_boxes: NDArray[np.int64]
    point_frame: str = "rectified"

    @property
    def n_trees(self) -> int:
        """Total number of trees."""
        return len(self.leaves)


def resolve_model_path(model: str) -> Path:
    """``model`` as a file: a known name (``bt630``, case-insensitive) or a path to an npz file."""
    name = MODEL_NAMES.get(str(model).lower())
    path = MODEL_DIR / name if name is not None else Path(model)
    if not path.is_file():
        known = ", ".join(sorted(MODEL_NAMES))
        raise InputError(path, f"VoxelJones model not found (detector.model is a name ({known}) or an npz path)")
    return path


def remap_boxes(boxes: NDArray[np.int64]) -> NDArray[np.int64]:
    """``(4, ..., 6)`` grid-frame boxes ``(x_lo, y_lo, z_lo, x_hi, y_hi, z_hi)`` per direction.

    The anchor box's grid footprint starts at the anchor origin; in all four directions its centre
    stays at grid offset (24, 16) (SPEC §4.2). Each map is a proper rotation of the anchor frame
    (no mirror), applied to half-open voxel intervals, so ``[lo, hi)`` maps to ``[c − hi, c − lo)``
    under a flip ``c − u``:

    0. forward: x = u, y = v
    1. backward: x = 48 − u, y = 32 − v (car turned by π)
    2. left: x = 8 + v, y = 40 − u (the car's +u axis points along grid −y: turned by −π/2)
    3. right: x = 40 − v, y = u − 8 (+u along grid +y: turned by +π/2)
    """
    u0, v0, z0, u1, v1, z1 = (boxes[..., i] for i in range(6))
    out = np.empty((4, *boxes.shape), dtype=np.int64)
    out[0] = boxes
    out[1] = np.stack([48 - u1, 32 - v1, z0, 48 - u0, 32 - v0, z1], axis=-1)
    out[2] = np.stack([8 + v0, 40 - u1, z0, 8 + v1, 40 - u0, z1], axis=-1)
    out[3] = np.stack([40 - v1, u0 - 8, z0, 40 - v0, u1 - 8, z1], axis=-1)
    return out


def arrays_digest(splits: NDArray, leaves: NDArray) -> str:
    """SHA-256 of a model's arrays (``splits`` as ``<i8``, then ``leaves`` as ``<f8``), for :data:`BT630_DIGEST`."""
    data = np.ascontiguousarray(splits, "<i8").tobytes() + np.ascontiguousarray(leaves, "<f8").tobytes()
    return hashlib.sha256(data).hexdigest()


def _point_frame(path: Path, arrays: dict[str, NDArray]) -> str:
    if "point_frame" in arrays:
        value = arrays["point_frame"]
        text = str(value.reshape(())) if value.dtype.kind == "U" and value.size == 1 else None
        if text not in POINT_FRAMES:
            got = repr(text) if text is not None else f"dtype {value.dtype} shape {value.shape}"
            raise InputError(path, f"'point_frame' must be one string, {' or '.join(POINT_FRAMES)}; got {got}")
        return text
    if arrays_digest(arrays["splits"], arrays["leaves"]) == BT630_DIGEST:
        return "unrectified"
    return "rectified"


def load_model(model: str | Path) -> Cascade:
    """Read and validate a VoxelJones npz (a name such as ``bt630`` or a path).

    Raises
    ------
    InputError
        Naming the file: unreadable, missing ``splits``/``leaves``, wrong shape or dtype, a box
        outside the anchor range or with lo > hi, NaN/infinite leaves or thresholds.
    """
    path = resolve_model_path(str(model)) if not isinstance(model, Path) else model
    if not path.is_file():
        raise InputError(path, "VoxelJones model not found")
    try:
        # Our own buffer: np.load leaks the handle it opens when the zip directory is corrupt; the bytes read
        # go to the run's input ledger (framework.inputs), so a changed model is a new cache key.
        raw = path.read_bytes()
        record_input(path, raw)
        with io.BytesIO(raw) as handle:
            loaded = np.load(handle, allow_pickle=False)
            if not isinstance(loaded, np.lib.npyio.NpzFile):  # a lone .npy array loads as an ndarray
                raise InputError(path, "expected a VoxelJones npz model (arrays 'splits' and 'leaves'), "
                                       "got a single .npy array")
            with loaded as data:
                arrays = {k: np.asarray(data[k]) for k in data.files}
    except InputError:
        raise
    except Exception as exc:
        raise InputError(path, f"expected a VoxelJones npz model, cannot read it ({type(exc).__name__}: {exc})"
                         ) from None
    for key in ("splits", "leaves"):
        if key not in arrays:
            raise InputError(path, f"VoxelJones model must hold arrays 'splits' and 'leaves'; missing {key!r}")
    splits, leaves = arrays["splits"], arrays["leaves"]
    if splits.dtype.kind not in "iu":
        raise InputError(path, f"'splits' must be integer voxel indices, got dtype {splits.dtype}")
    if leaves.dtype.kind != "f":
        raise InputError(path, f"'leaves' must be floating point, got dtype {leaves.dtype}")
    if splits.ndim != 3 or splits.shape[1:] != (8, 6):
        raise InputError(path, f"'splits' must have shape (T, 8, 6), got {splits.shape}")
    n_trees = splits.shape[0]
    if leaves.shape != (n_trees, 9):
        raise InputError(path, f"'leaves' must have shape ({n_trees}, 9) to match 'splits', got {leaves.shape}")
    n_coarse = DEFAULT_N_COARSE
    if "n_coarse" in arrays:
        value = arrays["n_coarse"]
        if value.dtype.kind not in "iu" or value.size != 1:
            raise InputError(path, f"'n_coarse' must be one integer, got dtype {value.dtype} shape {value.shape}")
        n_coarse = int(value.reshape(()))
    if not 1 <= n_coarse < n_trees:
        raise InputError(path, f"need more than n_coarse = {n_coarse} trees (a coarse and a fine stage), got {n_trees}")
    if not np.isfinite(leaves).all():
        raise InputError(path, "expected finite 'leaves' (leaf values and thresholds), found NaN or infinity")
    boxes = splits[:, :N_NODES].astype(np.int64)
    lo, hi = boxes[..., :3], boxes[..., 3:]
    limit = np.array([ANCHOR_U, ANCHOR_V, ANCHOR_Z])
    bad = (lo < 0) | (hi > limit) | (lo > hi)
    if bad.any():
        t, n, _ = np.argwhere(bad)[0]
        raise InputError(path, f"split box of tree {t} node {n} is {boxes[t, n].tolist()}: expected "
                               f"0 <= lo <= hi <= ({ANCHOR_U}, {ANCHOR_V}, {ANCHOR_Z}) in (u, v, z) voxels")
    point_frame = _point_frame(path, arrays)
    leaves = leaves.astype(np.float64)
    return Cascade(path=path, boxes=boxes, leaves=np.ascontiguousarray(leaves[:, :8]),
                   thresholds=np.ascontiguousarray(leaves[:, 8]), n_coarse=n_coarse,
                   grid_boxes=np.ascontiguousarray(remap_boxes(boxes)), point_frame=point_frame)
