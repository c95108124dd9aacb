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
        Missing file, a required key missing (message names it), a key given twice, a known key
        with the wrong number count, a non-number or NaN/inf, or a degenerate P2 / singular
        R0_rect / non-invertible Tr_velo_to_cam or Tr_imu_to_velo (message names the line).
    """
    path = Path(path)
    text = read_text(path)
    found: dict[str, np.ndarray] = {}
    where: dict[str, tuple[str, int]] = {}  # key → (spelling in the file, 1-based line)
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
        where[key] = (spelling, number)
    if not text.strip():
        raise InputError(path, f"empty file: expected calibration rows {', '.join(REQUIRED_KEYS)}")
    missing = [key for key in REQUIRED_KEYS if key not in found]
    if missing:
        names = ", ".join(" or ".join(CALIBRATION_KEYS[k][1]) for k in missing)
        raise InputError(path, f"missing calibration key {names}")
    _check_invertible(path, found, where)
    return Calibration(
        P2=found["P2"].reshape(3, 4),
        R0_rect=found["R0_rect"].reshape(3, 3),
        Tr_velo_to_cam=found["Tr_velo_to_cam"].reshape(3, 4),
        Tr_imu_to_velo=found["Tr_imu_to_velo"].reshape(3, 4),
        image_size=image_size,
    )


#: Below this, a 3×3 block counts as singular: |det| relative to the product of its row norms (1 for a
#: rotation, 0.74 for KITTI's camera matrices), so the test does not depend on units or focal length.
SINGULAR_TOLERANCE = 1e-6

#: Key → (what the row must be, what a singular one is), for the keys a run projects with or inverts.
_INVERTIBLE = {
    "P2": ("a camera projection (left 3x3 block invertible)", "a singular left 3x3 block"),
    "R0_rect": ("an invertible rotation", "a singular 3x3 matrix"),
    "Tr_velo_to_cam": ("a rigid transform (rotation block invertible)", "a singular rotation block"),
    "Tr_imu_to_velo": ("a rigid transform (rotation block invertible)", "a singular rotation block"),
}


def relative_determinant(block: np.ndarray) -> float:
    """|det| of a 3×3 block divided by the product of its row norms: in [0, 1], 0 when singular.

    Why relative: a projection's determinant is ~f² (5·10⁵ for KITTI), a rotation's 1; dividing by
    the row norms (Hadamard's bound) makes one tolerance fit both. Each row is first scaled by its
    largest entry, so values near the float limits neither overflow nor underflow.
    """
    rows = np.asarray(block, np.float64).reshape(3, 3)
    scale = np.max(np.abs(rows), axis=1)
    if not np.all(scale > 0):
        return 0.0
    rows = rows / scale[:, None]
    return float(abs(np.linalg.det(rows)) / np.prod(np.linalg.norm(rows, axis=1)))


def _check_invertible(path: Path, found: dict[str, np.ndarray], where: dict[str, tuple[str, int]]) -> None:
    """Reject a degenerate P2 (left 3×3 singular, e.g. all zeros) and non-invertible R0_rect / Tr_* rows.

    Why: such a file parses, and used to give a run with MOTA 0.0 (nothing projects into the image)
    that ``mode=check`` passed; the projection and the ego-motion transforms are inverted downstream.
    """
    for key, (expected, singular) in _INVERTIBLE.items():
        values = found[key]
        if relative_determinant(values.reshape(3, -1)[:, :3]) < SINGULAR_TOLERANCE:
            spelling, line = where[key]
            detail = "all zeros" if not np.any(values) else singular
            raise InputError(path, f"expected {expected} after {spelling}; got {detail}", line)


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
