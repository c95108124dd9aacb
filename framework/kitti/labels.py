"""KITTI tracking ground truth (``training/label_02/NNNN.txt``) → one :class:`GroundTruth` per frame.

Why every frame gets an entry: the evaluation counts ground truth (n_gt) and false positives per
frame, and a frame without labels is a frame where every estimate is a false positive; a missing
key would be indistinguishable from a reader bug. So frames 0 .. last labelled frame are all
present, unlabelled ones as empty records.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from framework.ground_truth import CATEGORY_CODES, DONTCARE, GroundTruth
from framework.kitti.parse_cache import parsed
from framework.kitti.parsing import MAX_FRAME, Lines, split_lines
from framework.types import Boxes

#: The 17 label_02 columns (an 18th ``score`` column, as in tracker output, is tolerated and ignored).
LABEL_COLUMNS = ("frame", "track_id", "type", "truncated", "occluded", "alpha", "x1", "y1", "x2", "y2",
                 "h", "w", "l", "x", "y", "z", "rot_y", "score")

#: Type names accepted besides the :data:`CATEGORY_CODES` keys. KITTI *tracking* labels spell the
#: seated-person class ``Person`` (sequences 0013 and 0019), the object benchmark ``Person_sitting``.
TYPE_ALIASES = {"Person": "Person_sitting"}

_DESCRIPTION = ("17 space-separated label columns "
                "(frame track_id type truncated occluded alpha x1 y1 x2 y2 h w l x y z rot_y)")


def _category_codes(lines: Lines, types: np.ndarray) -> np.ndarray:
    """int8 codes of the type column; the first unknown name is reported on its line."""
    names, inverse = np.unique(types, return_inverse=True)
    codes = np.empty(len(names), dtype=np.int8)
    for k, name in enumerate(names):
        name = str(name)
        code = CATEGORY_CODES.get(TYPE_ALIASES.get(name, name))
        if code is None:
            row = int(np.argmax(inverse == k))
            known = ", ".join([*CATEGORY_CODES, *TYPE_ALIASES])
            raise lines.error(row, f"expected an object type ({known}), got {name!r}")
        codes[k] = code
    return codes[inverse.reshape(-1)]


def _unique_track_ids(lines: Lines, frame: np.ndarray, track_id: np.ndarray, real: np.ndarray) -> None:
    """Raise on the first line (in file order) that repeats the (frame, track id) of an earlier real object.

    Why at parse time: the evaluation needs each ground-truth id at most once per frame and would
    otherwise fail only after every scene has been tracked, naming neither the file nor the line (a
    duplicated line is the usual cause: a merge or a copy-paste). DontCare rows all carry id -1 and
    are exempt.
    """
    rows = np.flatnonzero(real)
    if len(rows) < 2:
        return
    order = np.lexsort((rows, track_id[rows], frame[rows]))  # by frame, then id, then file order
    f, t, r = frame[rows][order], track_id[rows][order], rows[order]
    repeat = (f[1:] == f[:-1]) & (t[1:] == t[:-1])
    if not repeat.any():
        return
    k = 1 + int(np.argmin(np.where(repeat, r[1:], np.iinfo(np.int64).max)))  # the earliest repeating line
    first = k
    while first > 0 and f[first - 1] == f[k] and t[first - 1] == t[k]:
        first -= 1
    raise lines.error(int(r[k]), f"expected each track id once per frame, got track id {int(t[k])} again in "
                                 f"frame {int(f[k])} (first on line {int(lines.line[r[first]])})")


def read_tracking_labels(path: str | Path) -> dict[int, GroundTruth]:
    """Read one KITTI tracking label file.

    Parameters
    ----------
    path
        ``training/label_02/NNNN.txt``.

    Returns
    -------
    dict
        Frame → :class:`GroundTruth`, for every frame from 0 to the last labelled frame (empty records
        for unlabelled frames). Rows keep their file order within a frame. DontCare rows (sizes -1000,
        position -10) get zero-size BEV boxes at the origin: only their image box means anything.

    Raises
    ------
    InputError
        Missing or empty file, a line with a wrong number of columns, a non-number or NaN/inf, a
        non-integer frame/track id/occlusion, an unknown type, negative box sizes on a real object, or
        a track id given twice in one frame (reported on the second line).
    """
    return parsed(path, _parse_labels)


def _parse_labels(path: Path, text: str) -> dict[int, GroundTruth]:
    """:func:`read_tracking_labels` of the file's text (cached by content in :mod:`framework.kitti.parse_cache`)."""
    lines = split_lines(path, text, (17, 18), LABEL_COLUMNS, _DESCRIPTION)
    numbers = lines.floats([0, 1, *range(3, 17)])  # every column but the type
    frame = lines.integers(numbers[:, 0], 0, minimum=0, maximum=MAX_FRAME)
    track_id = lines.integers(numbers[:, 1], 1, minimum=-1)
    truncated = numbers[:, 2]
    occluded = lines.integers(numbers[:, 3], 4, minimum=-1, maximum=3)
    bbox2d = numbers[:, 5:9]
    hwl, xyz, rot_y = numbers[:, 9:12], numbers[:, 12:15], numbers[:, 15]
    category = _category_codes(lines, lines.strings(2))

    real = category != DONTCARE
    lines.nonnegative(hwl, real, "box sizes h, w, l")
    _unique_track_ids(lines, frame, track_id, real)
    hwl = np.where(real[:, None], hwl, 0.0)
    xyz = np.where(real[:, None], xyz, 0.0)
    rot_y = np.where(real, rot_y, 0.0)
    boxes = lines.camera_boxes(hwl, xyz, rot_y)

    order = np.argsort(frame, kind="stable")
    if np.any(order != np.arange(len(order))):
        frame, track_id, category, truncated, occluded, bbox2d = (
            a[order] for a in (frame, track_id, category, truncated, occluded, bbox2d))
        boxes = boxes.take(order)
    n_frames = int(frame[-1]) + 1
    starts = np.searchsorted(frame, np.arange(n_frames + 1))
    bev, z, half_height = boxes.bev, boxes.z, boxes.half_height

    # Checked above as whole columns: each frame's record is a read-only slice of them, not a checked copy.
    track_id, truncated, occluded, bbox2d = (np.ascontiguousarray(a, dtype) for a, dtype in (
        (track_id, np.int64), (truncated, np.float64), (occluded, np.int64), (bbox2d, np.float64)))
    category = np.ascontiguousarray(category, np.int8)
    out: dict[int, GroundTruth] = {}
    for f in range(n_frames):
        a, b = int(starts[f]), int(starts[f + 1])
        if a == b:
            out[f] = _empty(f)
            continue
        out[f] = GroundTruth.trusted(f, track_id[a:b], category[a:b], truncated[a:b], occluded[a:b], bbox2d[a:b],
                                     Boxes.trusted(bev[a:b], z[a:b], half_height[a:b]))
    return out


def _empty(frame: int) -> GroundTruth:
    """A frame without labels (boxes keep the height columns, like every labelled frame)."""
    return GroundTruth(frame, np.zeros(0, np.int64), np.zeros(0, np.int8), np.zeros(0), np.zeros(0, np.int64),
                       np.zeros((0, 4)), Boxes.empty(with_height=True))

