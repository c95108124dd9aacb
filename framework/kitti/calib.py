"""KITTI calibration files (``training/calib/NNNN.txt``) → :class:`Calibration`.

Why two spellings: the object devkit (and AB3DMOT's copy embedded here) writes ``R0_rect:``,
``Tr_velo_to_cam:``, ``Tr_imu_to_velo:``; the official tracking download writes ``R_rect``,
``Tr_velo_cam``, ``Tr_imu_velo``, with a space after the key and sometimes no colon. A user should
be able to point the benchmark at either without converting files.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from framework.errors import InputError
from framework.kitti.parsing import read_text
from framework.types import Calibration

#: Canonical key → (number count, accepted spellings).
CALIBRATION_KEYS: dict[str, tuple[int, tuple[str, ...]]] = {
    "P0": (12, ("P0",)),
    "P1": (12, ("P1",)),
    "P2": (12, ("P2",)),
    "P3": (12, ("P3",)),
    "R0_rect": (9, ("R0_rect", "R_rect")),
    "Tr_velo_to_cam": (12, ("Tr_velo_to_cam", "Tr_velo_cam")),
    "Tr_imu_to_velo": (12, ("Tr_imu_to_velo", "Tr_imu_velo")),
}

#: Keys a :class:`Calibration` needs; P0, P1 and P3 are checked when present but not required.
REQUIRED_KEYS = ("P2", "R0_rect", "Tr_velo_to_cam", "Tr_imu_to_velo")

_ALIASES = {spelling: key for key, (_, spellings) in CALIBRATION_KEYS.items() for spelling in spellings}


def _split_key(text: str) -> tuple[str, str]:
    """``"P2: 1 2 ..."``, ``"R_rect 1 2 ..."`` or ``"R_rect: 1 2"`` → (key, numbers text)."""
    head, *rest = text.split(None, 1)
    if ":" in head:
        key, _, tail = text.partition(":")
        return key.strip(), tail
    return head, rest[0] if rest else ""


def read_calibration(path: str | Path, image_size: tuple[int, int] = (1242, 375)) -> Calibration:
    """Read one KITTI calibration file (object-devkit or tracking key names).

    Parameters
    ----------
    path
        ``training/calib/NNNN.txt``.
    image_size
        (width, height) of camera 2 [px]. Calibration files do not state it; it depends on the
        recording day (1242×375 on 2011_09_26, the day of sequences 0000–0013).

    Returns
    -------
    Calibration
        P2, R0_rect, Tr_velo_to_cam and Tr_imu_to_velo. Unknown keys (e.g. ``calib_time``) are
        ignored.

    Raises
    ------
    InputError
        Missing file, a required key missing (message names it), a key given twice, or a known key
        with the wrong number count, a non-number or NaN/inf (message names the line).
    """
    path = Path(path)
    text = read_text(path)
    found: dict[str, np.ndarray] = {}
    for number, raw in enumerate(text.split("\n"), 1):
        stripped = raw.strip()
        if not stripped:
            continue
        spelling, rest = _split_key(stripped)
        key = _ALIASES.get(spelling)
        if key is None:
            continue
        count = CALIBRATION_KEYS[key][0]
        cells = rest.split()
        if len(cells) != count:
            raise InputError(path, f"expected {count} numbers after {spelling}, got {len(cells)}", number)
        try:
            values = np.array([float(c) for c in cells])
        except ValueError:
            bad = next(c for c in cells if not _is_float(c))
            raise InputError(path, f"expected {count} numbers after {spelling}, got {bad!r}", number) from None
        if not np.all(np.isfinite(values)):
            raise InputError(path, f"expected {count} finite numbers after {spelling}, got NaN or inf", number)
        if key in found:
            raise InputError(path, f"expected {key} once, found it again", number)
        found[key] = values
    if not text.strip():
        raise InputError(path, f"empty file: expected calibration rows {', '.join(REQUIRED_KEYS)}")
    missing = [key for key in REQUIRED_KEYS if key not in found]
    if missing:
        names = ", ".join(" or ".join(CALIBRATION_KEYS[k][1]) for k in missing)
        raise InputError(path, f"missing calibration key {names}")
    return Calibration(
        P2=found["P2"].reshape(3, 4),
        R0_rect=found["R0_rect"].reshape(3, 3),
        Tr_velo_to_cam=found["Tr_velo_to_cam"].reshape(3, 4),
        Tr_imu_to_velo=found["Tr_imu_to_velo"].reshape(3, 4),
        image_size=image_size,
    )


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
