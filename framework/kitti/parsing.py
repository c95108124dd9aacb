"""Shared text-table parsing for the KITTI readers: fast whole-file conversion, exact error lines.

Why a private helper: every KITTI text format is "one record per line, a fixed number of
columns", and every reader must obey the same error rule (one :class:`InputError` naming the file,
the 1-based line and what was expected; never a bare ``ValueError``). Conversion is done by
``np.loadtxt`` on all lines at once; only when that fails does a slow pass walk the lines to find
the first bad cell and say what is wrong with it.
"""

from __future__ import annotations

import os
import stat
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from framework.errors import InputError, RecordError
from framework.geometry.bev import camera_to_bev
from framework.inputs import record_input
from framework.types import Boxes

#: Largest frame number accepted. KITTI tracking sequences have at most 1,106 frames; a frame
#: number beyond this is a corrupt cell, and trusting it would allocate one record per frame.
MAX_FRAME = 99_999

_BOX_COLUMNS = "(h, w, l, x, y, z, rot_y)"

#: Largest magnitude of any integer column (exactly representable as float64).
MAX_INTEGER = 2**53

#: Largest text input read (labels, calibration, poses, OXTS, detections, tracker output). The
#: largest KITTI tracking text file, ``label_02/0019.txt``, is 1.5 MB (1,594,388 bytes) and a whole
#: sequence of detections is under 1 MB, so 200 MB leaves two orders of magnitude of headroom; a
#: file beyond it is a mistake (a wrong path, a concatenation, a runaway export), and reading it
#: would take several times its size in memory (bytes, text, line lists) before any line is checked.
MAX_TEXT_BYTES = 200 * 2**20

_TEXT_LIMIT_WHY = "expected a KITTI text file; the largest, label_02/0019.txt, is 1.5 MB"


def format_size(size: int) -> str:
    """A byte count for messages: ``"1.0 GB"``, ``"300 MB"``, ``"1.5 MB"``, ``"512 bytes"``."""
    if size >= 2**30:
        return f"{size / 2**30:.1f} GB"
    if size >= 2**20:
        mb = size / 2**20
        return f"{mb:.0f} MB" if mb == int(mb) or mb >= 100 else f"{mb:.1f} MB"
    if size >= 2**10:
        return f"{size / 2**10:.0f} KB"
    return f"{size} bytes"


def input_size(path: Path, limit: int, what: str, why: str) -> int:
    """Byte size of the regular file ``path``, refused before any read when it is over ``limit``.

    Why stat first: a corrupt or mistaken input (a 1 GB file where a label file belongs, a FIFO that
    never ends) must fail in one line and at once, not after the reader has pulled all of it into
    memory. Every ``OSError`` (missing file, broken symlink, symlink loop, no permission, a parent
    that is a file) becomes an :class:`InputError` naming ``path``.

    Parameters
    ----------
    limit
        Largest accepted size in bytes.
    what
        The kind of input, plural, for the message (``"text inputs"``).
    why
        What a real input of that kind weighs, for the message.
    """
    try:
        info = path.stat()
    except FileNotFoundError:
        if path.is_symlink():
            raise InputError(path, f"file not found (broken symbolic link to {os.readlink(path)})") from None
        raise InputError(path, "file not found") from None
    except OSError as err:  # ELOOP (symlink loop), EACCES, ENOTDIR (a parent is a file), ...
        raise InputError(path, f"cannot read file ({err.strerror})") from None
    if stat.S_ISDIR(info.st_mode):
        raise InputError(path, "expected a file, found a directory")
    if not stat.S_ISREG(info.st_mode):
        raise InputError(path, "expected a regular file, found a device, FIFO or socket (cannot read it safely)")
    if info.st_size > limit:
        raise InputError(path, f"file is {format_size(info.st_size)}; {what} are limited to {format_size(limit)} "
                               f"({why})")
    return info.st_size


def read_text(path: str | Path) -> str:
    """Whole file as text; a missing, unreadable, oversized or non-text file becomes an :class:`InputError`.

    A file over :data:`MAX_TEXT_BYTES` is refused before it is read. A leading UTF-8 byte-order mark
    (what some Windows editors write) is dropped: it is not part of the first cell.
    """
    path = Path(path)
    input_size(path, MAX_TEXT_BYTES, "text inputs", _TEXT_LIMIT_WHY)
    try:
        with path.open("rb") as handle:
            data = handle.read(MAX_TEXT_BYTES + 1)  # bounded: the file may have grown since the stat
        if len(data) > MAX_TEXT_BYTES:
            raise InputError(path, f"file grew past {format_size(MAX_TEXT_BYTES)} while being read; text inputs "
                                   f"are limited to {format_size(MAX_TEXT_BYTES)} ({_TEXT_LIMIT_WHY})")
        text = data.decode("utf-8-sig").replace("\r\n", "\n").replace("\r", "\n")  # as universal newlines
    except FileNotFoundError:
        raise InputError(path, "file not found") from None
    except IsADirectoryError:
        raise InputError(path, "expected a file, found a directory") from None
    except UnicodeDecodeError as err:
        raise InputError(path, f"expected a UTF-8 text file, found an undecodable byte at offset {err.start}") from None
    except OSError as err:
        raise InputError(path, f"cannot read file ({err.strerror})") from None
    record_input(path, data)
    return text


@dataclass(frozen=True, slots=True)
class Lines:
    """The non-blank lines of a text table, each checked to hold an accepted number of cells.

    Attributes
    ----------
    path
        The file, for error messages.
    rows
        The non-blank lines, stripped.
    line
        ``(N,)`` int64 1-based line number of each row in the file.
    separator
        ``None`` for whitespace-separated cells, else the delimiter (e.g. ``","``).
    names
        Column names, used in messages.
    """

    path: Path
    rows: list[str]
    line: NDArray[np.int64]
    separator: str | None
    names: Sequence[str]

    def __len__(self) -> int:
        return len(self.rows)

    def error(self, row: int, expected: str) -> InputError:
        """An :class:`InputError` located at row ``row`` (0-based among the non-blank lines)."""
        return InputError(self.path, expected, int(self.line[row]))

    def _column_label(self, column: int) -> str:
        return f"column {column + 1} ({self.names[column]})"

    def floats(self, columns: Sequence[int]) -> NDArray[np.float64]:
        """``(N, len(columns))`` float64; the first non-number or NaN/inf is reported on its line."""
        columns = list(columns)
        if not self.rows:
            return np.zeros((0, len(columns)))
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                values = np.loadtxt(self.rows, dtype=np.float64, delimiter=self.separator, usecols=columns,
                                    comments=None, ndmin=2)
        except ValueError:
            self._locate_non_number(columns)
            raise InputError(self.path, f"expected numbers in columns {[c + 1 for c in columns]}") from None
        bad = ~np.isfinite(values)
        if bad.any():
            row, k = (int(i) for i in np.argwhere(bad)[0])
            raise self.error(row, f"expected a finite number in {self._column_label(columns[k])}, "
                                  f"got {self._cell(row, columns[k])!r}")
        return values

    def strings(self, column: int) -> NDArray[np.str_]:
        """``(N,)`` the text of one column (e.g. the object type)."""
        if not self.rows:
            return np.zeros(0, dtype=np.str_)
        return np.loadtxt(self.rows, dtype=np.str_, delimiter=self.separator, usecols=[column], comments=None,
                          ndmin=1)

    def integers(self, values: NDArray[np.float64], column: int, minimum: int | None = None,
                 maximum: int = MAX_INTEGER) -> NDArray[np.int64]:
        """Check that ``values`` (column ``column``, already parsed) are whole numbers in range."""
        # Without a stated minimum the bound is symmetric: beyond 2**53 a float is no exact integer, and
        # the int64 cast of -1e300 would be undefined (NumPy warns and returns garbage).
        lower = -MAX_INTEGER if minimum is None else minimum
        bad = (values != np.round(values)) | (values > maximum) | (values < lower)
        if bad.any():
            row = int(np.argmax(bad))
            if maximum == MAX_INTEGER:
                bounds = "" if minimum is None else f" >= {minimum}"
            else:
                bounds = f" <= {maximum}" if minimum is None else f" in {minimum}..{maximum}"
            raise self.error(row, f"expected an integer{bounds} in {self._column_label(column)}, "
                                  f"got {self._cell(row, column)!r}")
        return values.astype(np.int64)

    def nonnegative(self, values: NDArray[np.float64], mask: NDArray[np.bool_] | None, what: str) -> None:
        """Raise on the first row (among ``mask``) where any of ``values`` ``(N, k)`` is negative."""
        bad = np.any(values < 0, axis=1)
        if mask is not None:
            bad &= mask
        if bad.any():
            row = int(np.argmax(bad))
            raise self.error(row, f"expected non-negative {what}, got {values[row].tolist()}")

    def camera_boxes(self, hwl: NDArray[np.float64], xyz: NDArray[np.float64], rot_y: NDArray[np.float64],
                     rows: NDArray[np.int64] | None = None) -> Boxes:
        """:func:`~framework.geometry.bev.camera_to_bev` of parsed columns, overflow reported on its line.

        Each value is finite, but the box's centre height ``y - h/2`` overflows for magnitudes near
        1.8e308; :class:`Boxes` would then reject it without naming the file. ``rows`` maps the rows of
        ``hwl`` to rows of this table when they are a subset (e.g. only Cars kept).
        """
        with np.errstate(over="ignore", invalid="ignore"):
            bad = ~np.isfinite(xyz[:, 1] - hwl[:, 0] / 2)
        if bad.any():
            k = int(np.argmax(bad))
            row = k if rows is None else int(rows[k])
            raise self.error(row, f"expected a box whose centre height y - h/2 is a finite number, got "
                                  f"h = {float(hwl[k, 0])!r}, y = {float(xyz[k, 1])!r}")
        try:
            return camera_to_bev(hwl, xyz, rot_y)
        except RecordError as error:  # a check above missed a case: still name the file and the line
            k = self._first_bad_box(hwl, xyz, rot_y)
            row = k if rows is None or k is None else int(rows[k])
            if row is None:
                raise InputError(self.path, f"expected boxes {_BOX_COLUMNS}: {error}") from error
            raise self.error(row, f"expected a box {_BOX_COLUMNS}: {error}") from error

    @staticmethod
    def _first_bad_box(hwl: NDArray[np.float64], xyz: NDArray[np.float64], rot_y: NDArray[np.float64]) -> int | None:
        """Index of the first box that :class:`Boxes` rejects on its own (slow: only on the error path)."""
        for k in range(len(hwl)):
            try:
                camera_to_bev(hwl[k:k + 1], xyz[k:k + 1], rot_y[k:k + 1])
            except RecordError:
                return k
        return None

    def _cell(self, row: int, column: int) -> str:
        return self.rows[row].split(self.separator)[column].strip()

    def _locate_non_number(self, columns: list[int]) -> None:
        """Slow pass: raise at the first cell of ``columns`` that NumPy's parser rejects.

        The test is NumPy's, not only ``float``'s: ``float`` also takes ``"1_0"`` and non-ASCII digits,
        which ``np.loadtxt`` refuses, and the bad cell must still be found on its line.
        """
        for row, text in enumerate(self.rows):
            cells = text.split(self.separator)
            for column in columns:
                if not _is_number(cells[column]):
                    raise self.error(row, f"expected a number in {self._column_label(column)}, "
                                          f"got {cells[column].strip()!r}")
        for row, text in enumerate(self.rows):  # every cell is a number: the line as a whole is not
            if not _parses(text, self.separator, columns):
                raise self.error(row, f"expected numbers in columns {[c + 1 for c in columns]}")


def _parses(text: str, separator: str | None, columns: Sequence[int]) -> bool:
    """True when ``np.loadtxt`` reads ``columns`` of the line ``text`` as float64 (NaN and inf included)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            np.loadtxt([text], dtype=np.float64, comments=None, delimiter=separator, usecols=list(columns), ndmin=2)
    except ValueError:
        return False
    return True


def _is_number(cell: str) -> bool:
    """True when ``np.loadtxt`` reads the cell as a float64.

    ``float`` is tried first (fast, and it refuses everything NumPy refuses); only what it accepts
    beyond NumPy (underscores, non-ASCII digits) goes to NumPy's parser.
    """
    try:
        float(cell)
    except ValueError:
        return False
    return (cell.isascii() and "_" not in cell) or _parses(cell, ",", [0])


def split_lines(path: str | Path, text: str, columns: Sequence[int], names: Sequence[str], description: str,
                separator: str | None = None, allow_empty: bool = False) -> Lines:
    """Check the cell count of every non-blank line of ``text`` and wrap the lines as :class:`Lines`.

    Parameters
    ----------
    path
        The file the text came from (for messages).
    text
        The file's content.
    columns
        Accepted cell counts per line (e.g. ``(17, 18)`` when a trailing score is tolerated).
    names
        Column names for messages.
    description
        What a line should hold, e.g. ``"15 comma-separated numbers (frame, type, ...)"``; the
        message reads ``expected <description>, got <n>``.
    separator
        ``None`` splits on whitespace; ``","`` on commas (cells may carry spaces).
    allow_empty
        If False, a file without any non-blank line is an error: for a per-sequence KITTI file an
        empty file means a failed download or export, not "no data".
    """
    path = Path(path)
    numbers: list[int] = []
    rows: list[str] = []
    counts: list[int] = []
    for number, raw in enumerate(text.split("\n"), 1):
        stripped = raw.strip()
        if stripped:
            numbers.append(number)
            rows.append(stripped)
            counts.append(len(stripped.split(separator)))
    if not rows and not allow_empty:
        raise InputError(path, f"empty file: expected lines of {description}")
    bad = ~np.isin(np.asarray(counts, dtype=np.int64), np.asarray(columns))
    if bad.any():
        row = int(np.argmax(bad))
        raise InputError(path, f"expected {description}, got {counts[row]}", numbers[row])
    return Lines(path, rows, np.asarray(numbers, dtype=np.int64), separator, names)
