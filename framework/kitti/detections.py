"""Pre-computed 3-D detections on KITTI tracking sequences → per-frame raw columns.

Why raw columns and not :class:`~framework.types.Detections`: turning a detector's score into a
probability and choosing a measurement covariance is the detector plugin's model (SPEC §1.3-1.4),
so this layer only reads what the files say: the boxes (converted to BEV), the raw score and the
2-D image box.

Two file layouts are read:

* AB3DMOT's per-sequence CSV ``<folder>/NNNN.txt``: ``frame, type, x1, y1, x2, y2, score, h, w, l,
  x, y, z, rot_y, alpha`` with type 2 = Car (1 = Pedestrian, 3 = Cyclist);
* KITTI-object text, one file per frame, ``type truncated occluded alpha x1 y1 x2 y2 h w l x y z
  rot_y score``, either as ``<folder>/NNNN/NNNNNN.txt`` or as PDFMHT's ``<folder>/SSfFFFF.txt``
  (``{sequence:02d}f{frame:04d}.txt``).

Frames without detections have no rows in a CSV, so every per-sequence reader returns an entry for
every frame from 0 to the last frame it saw; frames after that are empty too (use
:meth:`RawDetections.empty`).
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from framework.errors import InputError, RecordError
from framework.kitti.parse_cache import parsed
from framework.kitti.parsing import MAX_FRAME, read_text, split_lines
from framework.types import Boxes

CSV_COLUMNS = ("frame", "type", "x1", "y1", "x2", "y2", "score", "h", "w", "l", "x", "y", "z", "rot_y", "alpha")
OBJECT_COLUMNS = ("type", "truncated", "occluded", "alpha", "x1", "y1", "x2", "y2", "h", "w", "l", "x", "y", "z",
                  "rot_y", "score")

#: AB3DMOT's type codes in the CSV's second column.
AB3DMOT_TYPES = {1: "Pedestrian", 2: "Car", 3: "Cyclist"}

_CSV_DESCRIPTION = "15 comma-separated numbers (frame, type, x1, y1, x2, y2, score, h, w, l, x, y, z, rot_y, alpha)"
_OBJECT_DESCRIPTION = "16 space-separated columns (type truncated occluded alpha x1 y1 x2 y2 h w l x y z rot_y score)"


def _frozen(values: NDArray, shape_tail: tuple[int, ...], name: str) -> NDArray[np.float64]:
    """Read-only float64 copy with checked trailing shape (a record must not change under a tracker)."""
    out = np.array(values, dtype=np.float64, copy=True)
    if out.shape[1:] != shape_tail and out.size == 0:
        out = out.reshape((0, *shape_tail))
    if out.ndim != 1 + len(shape_tail) or out.shape[1:] != shape_tail:
        raise RecordError(f"raw detection {name} must have shape (N{''.join(f', {d}' for d in shape_tail)}), "
                          f"got {out.shape}")
    if not np.isfinite(out).all():
        raise RecordError(f"raw detection {name} contains NaN or infinity")
    out.flags.writeable = False
    return out


@dataclass(frozen=True, slots=True)
class RawDetections:
    """The detections of one frame as the file gives them.

    Attributes
    ----------
    frame
        Frame index within the sequence.
    boxes
        BEV boxes (with heights), from :func:`~framework.geometry.bev.camera_to_bev`.
    score
        ``(N,)`` the detector's raw score, any monotone scale (PointRCNN's can be negative).
    bbox2d
        ``(N, 4)`` image box x1, y1, x2, y2 [px] in camera 2.
    """

    frame: int
    boxes: Boxes
    score: NDArray[np.float64]
    bbox2d: NDArray[np.float64]

    def __post_init__(self) -> None:
        object.__setattr__(self, "score", _frozen(self.score, (), "score"))
        object.__setattr__(self, "bbox2d", _frozen(self.bbox2d, (4,), "bbox2d"))
        n = len(self.boxes)
        if len(self.score) != n or len(self.bbox2d) != n:
            raise RecordError(f"raw detections: {n} boxes, {len(self.score)} scores, "
                              f"{len(self.bbox2d)} image boxes")

    def __len__(self) -> int:
        return len(self.boxes)

    @staticmethod
    def empty(frame: int) -> RawDetections:
        """A frame without detections."""
        return RawDetections(frame, Boxes.empty(with_height=True), np.zeros(0), np.zeros((0, 4)))


@contextmanager
def _named(path: Path) -> Iterator[None]:
    """Re-raise a :class:`RecordError` of records built from ``path`` as an :class:`InputError` naming it.

    Why: the line checks above catch every bad cell with its line; a record that still refuses its
    columns must not reach the user as an error that names no file.
    """
    try:
        yield
    except RecordError as error:
        raise InputError(path, f"expected consistent detection columns: {error}") from error


def _per_frame(frame: NDArray[np.int64], n_frames: int, boxes: Boxes, score: NDArray,
               bbox2d: NDArray) -> dict[int, RawDetections]:
    """Split row-aligned columns into one record per frame 0 .. n_frames-1 (rows keep file order)."""
    order = np.argsort(frame, kind="stable")
    frame, score, bbox2d = frame[order], score[order], bbox2d[order]
    bev, z, half_height = boxes.bev[order], boxes.z[order], boxes.half_height[order]
    starts = np.searchsorted(frame, np.arange(n_frames + 1))
    out: dict[int, RawDetections] = {}
    for f in range(n_frames):
        a, b = int(starts[f]), int(starts[f + 1])
        out[f] = (RawDetections(f, Boxes(bev[a:b], z[a:b], half_height[a:b]), score[a:b], bbox2d[a:b])
                  if b > a else RawDetections.empty(f))
    return out


def read_sequence_csv(path: str | Path, keep_types: Sequence[int] = (2,)) -> dict[int, RawDetections]:
    """Read one AB3DMOT per-sequence detection CSV.

    Parameters
    ----------
    path
        ``<folder>/NNNN.txt``.
    keep_types
        AB3DMOT type codes to keep (:data:`AB3DMOT_TYPES`); Cars only by default.

    Returns
    -------
    dict
        Frame → :class:`RawDetections` for every frame from 0 to the last frame in the file.

    Raises
    ------
    InputError
        Missing or empty file, a line without 15 comma-separated numbers, a non-number or NaN/inf,
        a non-integer frame or type, or negative box sizes.
    """
    return parsed(path, _parse_sequence_csv, tuple(int(t) for t in keep_types))


def _parse_sequence_csv(path: Path, text: str, keep_types: tuple[int, ...]) -> dict[int, RawDetections]:
    """:func:`read_sequence_csv` of the file's text (cached by content in :mod:`framework.kitti.parse_cache`)."""
    lines = split_lines(path, text, (15,), CSV_COLUMNS, _CSV_DESCRIPTION, separator=",")
    values = lines.floats(range(15))
    frame = lines.integers(values[:, 0], 0, minimum=0, maximum=MAX_FRAME)
    kind = lines.integers(values[:, 1], 1)
    lines.nonnegative(values[:, 7:10], None, "box sizes h, w, l")
    n_frames = int(frame.max()) + 1
    keep = np.isin(kind, np.asarray(list(keep_types), dtype=np.int64))
    rows = np.flatnonzero(keep)
    values, frame = values[keep], frame[keep]
    boxes = lines.camera_boxes(values[:, 7:10], values[:, 10:13], values[:, 13], rows)
    with _named(path):
        return _per_frame(frame, n_frames, boxes, values[:, 6], values[:, 2:6])


def read_object_frame(path: str | Path, frame: int, keep_types: Sequence[str] = ("Car",)) -> RawDetections:
    """Read one KITTI-object-format detection file (one frame; an empty file means no detections).

    Parameters
    ----------
    path
        The frame's file.
    frame
        Its frame index (file names differ between layouts, so the caller says).
    keep_types
        Object types to keep; Cars only by default. Rows of other types are still checked.

    Raises
    ------
    InputError
        Missing file, a line without 16 columns, a non-number or NaN/inf, or negative box sizes.
    """
    path = Path(path)
    lines = split_lines(path, read_text(path), (16,), OBJECT_COLUMNS, _OBJECT_DESCRIPTION, allow_empty=True)
    if not len(lines):
        return RawDetections.empty(frame)
    values = lines.floats(range(1, 16))  # column k of the file is values[:, k - 1]
    lines.nonnegative(values[:, 7:10], None, "box sizes h, w, l")
    keep = np.isin(lines.strings(0), np.asarray(list(keep_types), dtype=np.str_))
    rows = np.flatnonzero(keep)
    values = values[keep]
    boxes = lines.camera_boxes(values[:, 7:10], values[:, 10:13], values[:, 13], rows)
    with _named(path):
        return RawDetections(frame, boxes, values[:, 14], values[:, 3:7])


def _frame_files(folder: Path, sequence: int) -> tuple[dict[int, Path], list[Path]]:
    """Per-frame files of ``sequence`` in either per-frame layout, and the patterns tried."""
    subfolder = folder / f"{sequence:04d}"
    tried = [subfolder / "NNNNNN.txt", folder / f"{sequence:02d}fFFFF.txt"]
    if subfolder.is_dir():
        pattern, files = re.compile(r"^(\d+)\.txt$"), subfolder.iterdir()
    else:
        pattern, files = re.compile(rf"^{sequence:02d}f(\d+)\.txt$"), folder.glob(f"{sequence:02d}f*.txt")
    found: dict[int, Path] = {}
    for file in files:
        match = pattern.match(file.name)
        if match and file.is_file():
            frame = int(match.group(1))
            if frame > MAX_FRAME:  # a stray 99999999.txt would make the reader build 10⁸ empty frames
                raise InputError(file, f"expected a frame number <= {MAX_FRAME} in the detection file name, "
                                       f"got {frame}")
            found[frame] = file
    return found, tried


def read_object_folder(folder: str | Path, sequence: int,
                       keep_types: Sequence[str] = ("Car",)) -> dict[int, RawDetections]:
    """Read per-frame KITTI-object detection files of one sequence.

    Layouts: ``<folder>/NNNN/NNNNNN.txt`` (preferred when the subfolder exists) or PDFMHT's
    ``<folder>/{sequence:02d}f{frame:04d}.txt``. Frames without a file up to the last file are empty
    (PDFMHT's scene 1 starts at frame 181).

    Raises
    ------
    InputError
        No frame file in either layout (the message lists both patterns), or a malformed file.
    """
    folder = Path(folder)
    found, tried = _frame_files(folder, sequence)
    if not found:
        raise InputError(folder, f"no detection files for sequence {sequence:04d}: expected "
                                 + " or ".join(map(str, tried)))
    out: dict[int, RawDetections] = {}
    for f in range(max(found) + 1):
        out[f] = read_object_frame(found[f], f, keep_types) if f in found else RawDetections.empty(f)
    return out


def read_detections(folder: str | Path, sequence: int) -> dict[int, RawDetections]:
    """Read the Car detections of ``sequence`` from ``folder``, whichever supported layout it uses.

    ``<folder>/NNNN.txt`` means AB3DMOT CSV (:func:`read_sequence_csv`); otherwise the per-frame
    layouts of :func:`read_object_folder` are tried.

    Raises
    ------
    InputError
        Nothing found (one line listing every path tried), or a malformed file.
    """
    folder = Path(folder)
    csv = folder / f"{sequence:04d}.txt"
    if csv.is_file():
        return read_sequence_csv(csv)
    found, tried = _frame_files(folder, sequence)
    if not found:
        raise InputError(folder, f"no detections for sequence {sequence:04d}: expected "
                                 + " or ".join(map(str, [csv, *tried])))
    return read_object_folder(folder, sequence)


# --- 2-D (image-only) detections -----------------------------------------------------------------

DETECTIONS_2D_COLUMNS = ("frame", "x1", "y1", "x2", "y2", "score")
_2D_DESCRIPTION = "6 comma-separated numbers (frame, x1, y1, x2, y2, score)"


@dataclass(frozen=True, slots=True)
class RawDetections2D:
    """The image-box detections of one frame as a 2-D detector's file gives them.

    Why a separate record from :class:`RawDetections`: a 2-D detector (e.g. RRC) has no 3-D box,
    and turning an image box into a BEV measurement needs the camera and the ground, which is the
    detector plugin's model, not the reader's.

    Attributes
    ----------
    frame
        Frame index within the sequence.
    bbox2d
        ``(N, 4)`` image box x1, y1, x2, y2 [px] in camera 2 (x2 ≥ x1, y2 ≥ y1).
    score
        ``(N,)`` the detector's raw score.
    """

    frame: int
    bbox2d: NDArray[np.float64]
    score: NDArray[np.float64]

    def __post_init__(self) -> None:
        object.__setattr__(self, "bbox2d", _frozen(self.bbox2d, (4,), "bbox2d"))
        object.__setattr__(self, "score", _frozen(self.score, (), "score"))
        if len(self.score) != len(self.bbox2d):
            raise RecordError(f"raw 2-D detections: {len(self.bbox2d)} image boxes, {len(self.score)} scores")

    def __len__(self) -> int:
        return len(self.score)

    @staticmethod
    def empty(frame: int) -> RawDetections2D:
        """A frame without detections."""
        return RawDetections2D(frame, np.zeros((0, 4)), np.zeros(0))


def read_2d_detections(path: str | Path, score_range: tuple[float, float] | None = None
                       ) -> dict[int, RawDetections2D]:
    """Read one per-sequence file of 2-D detections, ``frame,x1,y1,x2,y2,score`` per line.

    This is the layout of the RRC car detections embedded under ``detections/rrc_2d_car/NNNN.txt``
    (DeepFusionMOT's copy). Rows keep their file order within a frame.

    Parameters
    ----------
    path
        ``<folder>/NNNN.txt``.
    score_range
        If given, ``(low, high)``: every score must lie in ``[low, high]`` (a plugin whose score
        mapping needs, e.g., probabilities in [0, 1] says so here, so the error names the line).

    Returns
    -------
    dict
        Frame → :class:`RawDetections2D` for every frame from 0 to the last frame in the file
        (frames without a row are empty).

    Raises
    ------
    InputError
        Missing or empty file, a line without 6 comma-separated numbers, a non-number or NaN/inf,
        a non-integer or negative frame, a box with x2 < x1 or y2 < y1, or a score outside
        ``score_range`` (each message names the file and line).
    """
    path = Path(path)
    lines = split_lines(path, read_text(path), (6,), DETECTIONS_2D_COLUMNS, _2D_DESCRIPTION, separator=",")
    values = lines.floats(range(6))
    frame = lines.integers(values[:, 0], 0, minimum=0, maximum=MAX_FRAME)
    box = values[:, 1:5]
    for lo, hi, names in ((0, 2, "x2 >= x1"), (1, 3, "y2 >= y1")):
        bad = box[:, hi] < box[:, lo]
        if bad.any():
            row = int(np.argmax(bad))
            raise lines.error(row, f"expected an image box with {names}, got x1, y1, x2, y2 = {box[row].tolist()}")
    if score_range is not None:
        low, high = score_range
        bad = (values[:, 5] < low) | (values[:, 5] > high)
        if bad.any():
            row = int(np.argmax(bad))
            raise lines.error(row, f"expected a score in [{low}, {high}] in column 6 (score), "
                                   f"got {float(values[row, 5])!r}")
    order = np.argsort(frame, kind="stable")
    frame, box, score = frame[order], box[order], values[order, 5]
    n_frames = int(frame[-1]) + 1
    starts = np.searchsorted(frame, np.arange(n_frames + 1))
    out: dict[int, RawDetections2D] = {}
    with _named(path):
        for f in range(n_frames):
            a, b = int(starts[f]), int(starts[f + 1])
            out[f] = RawDetections2D(f, box[a:b], score[a:b]) if b > a else RawDetections2D.empty(f)
    return out
