"""Parsed input files, reused within a process while their content is unchanged.

Why: every run of a multirun worker reads the same label and detection files again (a paper-table
grid parses each label file dozens of times), and parsing a KITTI text table costs far more than
reading it. The file is still read every time — so the run's input ledger records it with its digest
(:func:`framework.kitti.parsing.read_text`) and an edited file can never be served stale — but the text
is parsed only when its content (a BLAKE2 digest of the text) has not been seen for that path and
parser. Results are shared between callers, so parsers must return immutable records (read-only arrays
in frozen dataclasses); dicts of such records are handed out as fresh shallow copies.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from collections.abc import Callable, Hashable
from pathlib import Path
from typing import TypeVar

from framework.kitti.parsing import read_text

T = TypeVar("T")

#: Parses kept per process: the 21 label files and the detection files of one detector, with room to spare.
MAX_ENTRIES = 96

_ENTRIES: OrderedDict[tuple, object] = OrderedDict()


def parsed(path: str | Path, parse: Callable[[Path, str], T], *options: Hashable) -> T:
    """``parse(path, text, *options)`` of the file's current text, from the cache when the text is unchanged.

    Errors are not cached: a malformed file raises its :class:`~framework.errors.InputError` every time.
    """
    path = Path(path)
    text = read_text(path)
    key = (parse.__module__, parse.__qualname__, str(path.resolve()), options,
           hashlib.blake2b(text.encode("utf-8"), digest_size=20).digest())
    if key in _ENTRIES:
        _ENTRIES.move_to_end(key)
        result = _ENTRIES[key]
    else:
        result = parse(path, text, *options)
        _ENTRIES[key] = result
        while len(_ENTRIES) > MAX_ENTRIES:
            _ENTRIES.popitem(last=False)
    return dict(result) if isinstance(result, dict) else result  # type: ignore[return-value]


def clear() -> None:
    """Forget every parse (tests)."""
    _ENTRIES.clear()
