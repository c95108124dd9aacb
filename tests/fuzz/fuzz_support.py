"""Shared machinery of the parser fuzz tests: real lines, their mutations, the error contract, case counts.

The contract every parser is held to (the reliability issue): on any input a call either parses (and the
result is sane: right shapes, finite numbers) or raises the project's own error, whose message is ONE line,
starts with the file, names the line where one applies and says what was expected. Nothing else may
escape: no bare ``ValueError``/``IndexError``/``KeyError``/``UnicodeDecodeError``, and no NumPy
``RuntimeWarning`` either (on the command line a warning is extra lines on stderr).

Mutated text files start from real lines of the embedded data (``data/kitti``, ``data/kitti_object``) and
keep track of which lines a mutation touched ("dirty" lines): the untouched lines are real, so an error that
names a line must name a dirty one. A mutation that only changes layout (CRLF, a BOM, tabs, trailing
spaces, blank lines) must not change the parse at all.
"""

from __future__ import annotations

import dataclasses
import tempfile
import warnings
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from framework.errors import InputError, PersistBenchError
from framework.kitti.layout import default_root

REPO = Path(__file__).resolve().parents[2]
KITTI = default_root()
KITTI_OBJECT = REPO / "data" / "kitti_object"

#: Cases run per parser in this session, and how many of them raised the project's error (printed by
#: ``conftest.py`` at the end of the run).
CASES: Counter[str] = Counter()
ERRORS: Counter[str] = Counter()


def fuzz_settings(max_examples: int) -> settings:
    """Reproducible Hypothesis settings: fixed seed, no example database, no deadline."""
    return settings(max_examples=max_examples, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much])


def fuzz_test(check: Callable[..., None], strategies: Sequence[st.SearchStrategy], max_examples: int, *,
              examples: Sequence[tuple] = (), slow: bool = False) -> Callable[[], None]:
    """A Hypothesis test of ``check`` on ``strategies``; ``examples`` (the bugs this suite found) always run.

    ``slow`` marks the test for the slow suite (``-m slow``), which is deselected by default.
    """
    test = given(*strategies)(check)
    for case in examples:
        test = example(*case)(test)
    test = fuzz_settings(max_examples)(test)
    return pytest.mark.slow(test) if slow else test


def fuzz_pair(check: Callable[..., None], strategies: Sequence[st.SearchStrategy], fast: int, slow: int,
              examples: Sequence[tuple] = ()) -> tuple[Callable[[], None], Callable[[], None]]:
    """(default-suite test with ``fast`` examples, slow-suite test with ``slow`` examples) of one property."""
    return (fuzz_test(check, strategies, fast, examples=examples),
            fuzz_test(check, strategies, slow, examples=examples, slow=True))


def edited(line: str, separator: str | None = None, **cells: str) -> TextCase:
    """A one-line file: real ``line`` with cells replaced (``c7="1e308"`` sets the 8th cell), for ``examples``."""
    parts = line.split(separator)
    for key, value in cells.items():
        parts[int(key.removeprefix("c"))] = value
    data = ((separator or " ").join(parts) + "\n").encode("utf-8")
    return TextCase(data, None, frozenset({1}), ("regression",))


@contextmanager
def scratch_dir() -> Iterator[Path]:
    """A fresh temporary directory per example (function-scoped fixtures do not mix with ``@given``)."""
    with tempfile.TemporaryDirectory(prefix="pb-fuzz-") as name:
        yield Path(name)


def real_lines(path: Path) -> list[str]:
    """The non-blank lines of an embedded file, as the file has them."""
    return [line for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]


# --- tokens a mutation writes into a cell -------------------------------------------------------

#: Cells chosen to hit the corners of number parsing: NaN/inf spellings, overflow, near-integers,
#: what Python's ``float`` takes but NumPy's parser refuses (``1_0``, non-ASCII digits), separators,
#: control and format characters, and the key words of the formats themselves.
BAD_TOKENS: tuple[str, ...] = (
    "nan", "NaN", "-nan", "+nan", "inf", "-inf", "+inf", "Infinity", "-Infinity", "1e400", "-1e400", "1e308",
    "-1.7e308", "1.7976931348623157e308", "-1.7976931348623157e308", "1e-400", "4.9e-324", "9" * 40,
    "9007199254740993", "-9007199254740993", "1e16", "-1e300", "99999", "100000", "-0", "0", "-1", "-2", "3",
    "4", "-1000", "4.5", "0.5", "1.0000001", "-0.0", "1E5", "+1.5", ".5", "5.", "0x1F", "1_0", "١٢", "０",
    "1,5", "1.2.3", "--1", "+", "-", ".", "e5", "1e", "1e+", "nan(1)", "True", "None", "null", "abc", "",
    "💥", "é", "\x00", "\x7f", "\ufeff", "\u2028", "\u00a0", "\u200b", "#", ";", '"1"', "'", "\\", "Car",
    "DontCare", "Person", "Van", "car", "P2:", "R_rect", "R0_rect:", "Tr_velo_cam", "Tr_imu_to_velo:", ":",
    " ", "\t", "\x0b", "\x0c",
)

_NO_NEWLINE = st.characters(blacklist_characters="\n\r", blacklist_categories=("Cs",))


def _format_float(value: float, style: int) -> str:
    return (repr(value), f"{value:.17g}", f"{value:e}", f"{value:.2f}", str(int(value)) if np.isfinite(value)
            and abs(value) < 1e18 else repr(value))[style]


#: Magnitudes at the edge of float64: each is finite, but sums and products of two of them overflow.
EXTREMES = ("1.7e308", "1.79e308", "1e308", "9e307", "1.7976931348623157e308", "1e200", "9007199254740993")

#: Digit sets Python's ``float`` reads but NumPy's parser does not (copy-paste from localised software).
UNICODE_DIGITS = ("٠١٢٣٤٥٦٧٨٩", "０１２３４５６７８９", "०१२३४५६७८९", "𝟎𝟏𝟐𝟑𝟒𝟓𝟔𝟕𝟖𝟗")


def _localised(cell: str, digits: str | None) -> str:
    """``cell`` with its ASCII digits in another script, or (``digits=None``) with ``_`` between digits."""
    if digits is None:
        return "".join(c + "_" if c.isdigit() and k + 1 < len(cell) and cell[k + 1].isdigit() else c
                       for k, c in enumerate(cell))
    return "".join(digits[int(c)] if "0" <= c <= "9" else c for c in cell)


def cell_token() -> st.SearchStrategy[str]:
    """A cell: a bad token, a random float in some notation, a random integer, or random text."""
    return st.one_of(
        st.sampled_from(BAD_TOKENS),
        st.sampled_from(BAD_TOKENS),
        st.builds(_format_float, st.floats(allow_nan=True, allow_infinity=True), st.integers(0, 4)),
        st.integers(-(2**70), 2**70).map(str),
        st.text(_NO_NEWLINE, max_size=8),
    )


# --- mutated text files -------------------------------------------------------------------------

@dataclass(frozen=True)
class TextCase:
    """A mutated text file.

    Attributes
    ----------
    data
        The file's bytes; ``None`` means the file does not exist.
    clean
        The same rows, canonically written (one ``\\n`` per line, single separators), when no mutation
        touched a row's content: ``data`` must then parse exactly like ``clean``. ``None`` otherwise.
    dirty
        1-based lines of ``data`` whose content a mutation changed, or ``None`` when raw bytes were
        mutated (line numbers unknown).
    notes
        What was done, for the failure report.
    """

    data: bytes | None
    clean: bytes | None
    dirty: frozenset[int] | None
    notes: tuple[str, ...]


def _split(text: str, separator: str | None) -> list[str]:
    return text.split(separator) or [""]


def _join(cells: list[str], separator: str | None) -> str:
    return (separator or " ").join(cells)


@st.composite
def text_cases(draw: st.DrawFn, lines: Sequence[str], separator: str | None = None, *, max_rows: int = 12,
               start_limit: int | None = None, duplicates_dirty: bool = False,
               whole_file: bool = True) -> TextCase:
    """A window of ``lines`` (real lines of one file), mutated.

    Parameters
    ----------
    lines
        Real lines of the format (non-blank).
    separator
        ``None`` for whitespace-separated cells, ``","`` for CSV.
    max_rows
        Longest window (short files keep examples fast; ``whole_file`` sometimes takes all of it).
    start_limit
        Windows start among the first ``start_limit`` lines (label files: low frame numbers keep the
        per-frame dict small).
    duplicates_dirty
        A duplicated line counts as touched (calibration: a key given twice is an error).
    """
    notes: list[str] = []
    n = len(lines)
    if whole_file and draw(st.integers(0, 30)) == 30:
        rows = [[text, False] for text in lines]
        notes.append("whole file")
    else:
        start = draw(st.integers(0, max(0, min(n, start_limit or n) - 1)))
        length = draw(st.integers(0, max_rows))
        rows = [[text, False] for text in lines[start:start + length]]
        notes.append(f"lines {start + 1}..{start + len(rows)}")

    for _ in range(draw(st.integers(0, 3))):
        op = draw(st.sampled_from(("cell", "cell", "cell", "extremes", "extremes", "extremes", "digits", "drop cell",
                                   "add cell", "swap cells", "truncate", "garbage", "duplicate", "delete",
                                   "swap lines", "join lines")))
        if not rows:
            op = "garbage"
            rows.append(["", True])
        i = draw(st.integers(0, len(rows) - 1))
        text, _ = rows[i]
        cells = _split(text, separator)
        if op == "cell":
            k = draw(st.integers(0, len(cells) - 1))
            cells[k] = draw(cell_token())
            rows[i] = [_join(cells, separator), True]
        elif op == "extremes":  # a few cells of one row at the edge of float64, random signs
            chosen = draw(st.permutations(range(len(cells))))[:draw(st.integers(1, 6))]
            for k in chosen:
                cells[k] = draw(st.sampled_from(("", "-"))) + draw(st.sampled_from(EXTREMES))
            rows[i] = [_join(cells, separator), True]
        elif op == "digits":
            k = draw(st.integers(0, len(cells) - 1))
            cells[k] = _localised(cells[k], draw(st.one_of(st.none(), st.sampled_from(UNICODE_DIGITS))))
            rows[i] = [_join(cells, separator), True]
        elif op == "drop cell":
            del cells[draw(st.integers(0, len(cells) - 1))]
            rows[i] = [_join(cells, separator), True]
        elif op == "add cell":
            cells.insert(draw(st.integers(0, len(cells))), draw(cell_token()))
            rows[i] = [_join(cells, separator), True]
        elif op == "swap cells" and len(cells) > 1:
            a, b = draw(st.lists(st.integers(0, len(cells) - 1), min_size=2, max_size=2, unique=True))
            cells[a], cells[b] = cells[b], cells[a]
            rows[i] = [_join(cells, separator), True]
        elif op == "truncate":
            rows[i] = [text[:draw(st.integers(0, max(0, len(text) - 1)))], True]
        elif op == "garbage":
            rows[i] = [draw(st.text(_NO_NEWLINE, max_size=60)), True]
        elif op == "duplicate":
            rows.insert(i, [rows[i][0], rows[i][1] or duplicates_dirty])
        elif op == "delete":
            del rows[i]
        elif op == "swap lines" and len(rows) > 1:
            j = draw(st.integers(0, len(rows) - 1))
            rows[i], rows[j] = rows[j], rows[i]
        elif op == "join lines" and i + 1 < len(rows):
            rows[i] = [rows[i][0] + (separator or " ") + rows[i + 1][0], True]
            del rows[i + 1]
        notes.append(f"{op} at row {i + 1}")

    # Layout noise, which must not change the parse: line ends, blank lines, cell separators,
    # leading/trailing whitespace, a BOM, the final newline.
    eol = draw(st.sampled_from(("\n", "\n", "\r\n", "\r")))
    spaced = draw(st.booleans())
    out_lines: list[str] = []
    dirty: set[int] = set()
    for text, touched in rows:
        while draw(st.integers(0, 9)) == 9:
            out_lines.append(draw(st.sampled_from(("", " ", "\t", "  \t "))))
        if spaced and not touched:
            cells = [c.strip() for c in text.split(separator)] if separator else text.split()
            glue = draw(st.sampled_from((" ", "  ", "\t", " \t"))) if separator is None else \
                draw(st.sampled_from((",", ", ", " ,", " , ")))
            text = draw(st.sampled_from(("", " ", "\t"))) + glue.join(cells) + draw(st.sampled_from(("", " ", "\t ")))
        out_lines.append(text)
        if touched:
            dirty.add(len(out_lines))
    final = draw(st.sampled_from(("", eol, eol + eol)))
    bom = draw(st.integers(0, 9)) == 9
    text = ("\ufeff" if bom else "") + eol.join(out_lines) + (final if out_lines else "")
    notes.append(f"eol={eol!r} spaced={spaced} bom={bom}")
    data = text.encode("utf-8")
    clean = None
    if not any(touched for _, touched in rows):
        canonical = [(" " if separator is None else separator).join(
            [c.strip() for c in t.split(separator)] if separator else t.split()) for t, _ in rows]
        clean = ("\n".join(canonical) + "\n").encode("utf-8") if canonical else b""

    # Raw byte damage (line numbers become unknown).
    byte_op = draw(st.sampled_from(("none",) * 12 + ("insert bytes", "invalid utf-8", "cut bytes", "random file")))
    if byte_op != "none":
        notes.append(byte_op)
        clean, dirty_out = None, None
        if byte_op == "insert bytes":
            at = draw(st.integers(0, len(data)))
            data = data[:at] + draw(st.binary(min_size=1, max_size=8)) + data[at:]
        elif byte_op == "invalid utf-8":
            at = draw(st.integers(0, len(data)))
            data = data[:at] + draw(st.sampled_from((b"\xff", b"\xc3", b"\xe2\x82", b"\xed\xa0\x80"))) + data[at:]
        elif byte_op == "cut bytes":
            data = data[:draw(st.integers(0, len(data)))]
        else:
            data = draw(st.binary(max_size=300))
        return TextCase(data, None, dirty_out, tuple(notes))
    return TextCase(data, clean, frozenset(dirty), tuple(notes))


class Blob:
    """A mutated binary file and how it was made (the repr stays short: a failing case prints it)."""

    __slots__ = ("data", "notes")

    def __init__(self, data: bytes, notes: tuple[str, ...]) -> None:
        self.data, self.notes = data, notes

    def __repr__(self) -> str:
        return f"Blob({len(self.data)} bytes, notes={self.notes!r}, head={self.data[:48]!r})"


def decoded_line_count(data: bytes) -> int:
    """Lines of ``data`` as the readers count them (universal newlines)."""
    text = data.decode("utf-8", errors="replace")
    return text.replace("\r\n", "\n").replace("\r", "\n").count("\n") + 1


# --- the contract ----------------------------------------------------------------------------------

#: Phrases of a file-level message (no line applies).
FILE_LEVEL = ("empty file", "file not found", "UTF-8", "directory", "cannot read")
#: A message must say what was expected, in one of these words.
EXPECTATION_WORDS = ("expected", "must", "missing", "not found", "cannot read", "need")


def check_error(error: PersistBenchError, path: Path, *, data: bytes | None = None,
                dirty: frozenset[int] | None = None, file_level: Sequence[str] = FILE_LEVEL,
                error_type: type[PersistBenchError] = InputError) -> None:
    """Assert the one-line contract on an error raised while reading ``path``."""
    message = str(error)
    assert isinstance(error, error_type), f"{type(error).__name__}: {message}"
    assert len(message.splitlines()) == 1 and message == message.strip(), f"not one line: {message!r}"
    assert message.startswith(str(path)), f"message does not start with the file {path}: {message!r}"
    assert any(word in message for word in EXPECTATION_WORDS), f"does not say what was expected: {message!r}"
    line = getattr(error, "line", None)
    if line is not None:
        assert message.startswith(f"{error.path}:{line}: "), message
        if data is not None:
            assert 1 <= line <= decoded_line_count(data), f"line {line} outside the file: {message!r}"
        if dirty is not None:
            assert line in dirty, f"error on line {line}, but only lines {sorted(dirty)} were mutated: {message!r}"
    else:
        assert any(phrase in message for phrase in file_level), f"a line-level problem without a line: {message!r}"


def call(parser: str | None, function: Callable[[], Any],
         expected: tuple[type[Exception], ...] = (PersistBenchError,)) -> tuple[Any, Any]:
    """Run one case of ``parser``: (result, None) or (None, the expected error); anything else fails.

    NumPy's RuntimeWarnings are turned into errors: on the command line they would be extra lines.
    ``parser=None`` runs without counting a case (a second read of the same case).
    """
    if parser is not None:
        CASES[parser] += 1
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        warnings.simplefilter("error", UserWarning)
        try:
            return function(), None
        except expected as error:
            if parser is not None:
                ERRORS[parser] += 1
            return None, error


def run_text_case(parser: str, read: Callable[[Path], Any], case: TextCase, name: str,
                  sane: Callable[[Any], None], *, file_level: Sequence[str] = FILE_LEVEL,
                  line_rule: bool = True) -> Any:
    """Write ``case`` as ``name`` in a scratch directory, read it and check the contract.

    ``line_rule``: an error's line must be a mutated one (False where one line's validity depends on
    another, e.g. calibration keys given twice).
    """
    with scratch_dir() as root:
        path = root / name
        if case.data is not None:
            path.write_bytes(case.data)
        result, error = call(parser, lambda: read(path))
        if error is not None:
            check_error(error, path, data=case.data, dirty=case.dirty if line_rule else None,
                        file_level=file_level)
        else:
            sane(result)
        if case.clean is not None:
            clean_path = root / f"clean-{name}"
            clean_path.write_bytes(case.clean)
            clean_result, clean_error = call(None, lambda: read(clean_path))
            if error is None:
                assert clean_error is None, f"layout noise changed the parse: clean raised {clean_error}"
                assert_same(result, clean_result)
            else:
                assert clean_error is not None, f"layout noise broke the parse: {error}"
        return result


def assert_same(a: Any, b: Any, where: str = "result") -> None:
    """Deep equality of parse results (dicts, dataclasses, arrays with NaN, scalars)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), f"{where}: keys differ"
        for key in a:
            assert_same(a[key], b[key], f"{where}[{key!r}]")
    elif dataclasses.is_dataclass(a) and not isinstance(a, type):
        assert type(a) is type(b), f"{where}: {type(a)} vs {type(b)}"
        for f in dataclasses.fields(a):
            if f.name != "path":
                assert_same(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.shape == b.shape and a.dtype == b.dtype, f"{where}: array differs"
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), f"{where}: values differ"
    elif isinstance(a, tuple | list):
        assert len(a) == len(b), f"{where}: length differs"
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{where}[{k}]")
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


def assert_finite(*arrays: np.ndarray) -> None:
    for array in arrays:
        if array is not None:
            assert np.isfinite(np.asarray(array, dtype=np.float64)).all(), "non-finite value in a parsed result"


def check_missing_and_directory(parser: str, read: Callable[[Path], Any], name: str,
                                file_level: Sequence[str] = FILE_LEVEL) -> None:
    """A missing file and a directory in the file's place are file-level errors naming the path."""
    with scratch_dir() as root:
        for path in (root / name, root / "folder" / name):
            if path.parent != root:
                path.mkdir(parents=True)  # a directory where the file should be
            _, error = call(parser, lambda path=path: read(path))
            assert error is not None, f"{path}: read a {'directory' if path.exists() else 'missing file'}"
            check_error(error, path, file_level=file_level)
