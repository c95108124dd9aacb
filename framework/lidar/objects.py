"""A KITTI *object* tree (``training/{velodyne,label_2,calib}/NNNNNN.*``): paths and the label reader.

Why here: the six embedded object frames are the only real KITTI sweeps with labels we hold, and
the simulator is validated on them (:mod:`framework.lidar.validation`). Their labels use the object
benchmark's 15-column ``label_2`` format (type first, no frame or track id); they are turned into
the same BEV :class:`~framework.types.Boxes` as tracking labels so one scene builder serves both.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from framework.ground_truth import CATEGORY_CODES, DONTCARE
from framework.kitti.calib import read_calibration
from framework.kitti.labels import TYPE_ALIASES
from framework.kitti.parsing import read_text, split_lines
from framework.types import Boxes, Calibration

OBJECT_COLUMNS = ("type", "truncated", "occluded", "alpha", "x1", "y1", "x2", "y2", "h", "w", "l", "x", "y", "z",
                  "rot_y", "score")


def object_paths(object_root: str | Path, index: int) -> dict[str, Path]:
    """``velodyne``, ``label`` and ``calib`` paths of object frame ``index`` under ``object_root``."""
    training = Path(object_root) / "training"
    return {"velodyne": training / "velodyne" / f"{index:06d}.bin",
            "label": training / "label_2" / f"{index:06d}.txt",
            "calib": training / "calib" / f"{index:06d}.txt"}


def read_object_labels(path: str | Path) -> tuple[np.ndarray, Boxes]:
    """Read a ``label_2`` file → (``(N,)`` int8 category codes, BEV boxes), DontCare rows dropped.

    Raises
    ------
    InputError
        Missing file, a wrong column count, a non-number or an unknown type (message names the line).
    """
    path = Path(path)
    lines = split_lines(path, read_text(path), (15, 16), OBJECT_COLUMNS,
                        "15 space-separated label_2 columns "
                        "(type truncated occluded alpha x1 y1 x2 y2 h w l x y z rot_y)")
    numbers = lines.floats(range(1, 15))
    names = lines.strings(0)
    codes = np.empty(len(names), np.int8)
    for row, name in enumerate(names):
        code = CATEGORY_CODES.get(TYPE_ALIASES.get(str(name), str(name)))
        if code is None:
            raise lines.error(row, f"expected an object type ({', '.join(CATEGORY_CODES)}), got {name!r}")
        codes[row] = code
    keep = codes != DONTCARE
    hwl, xyz, rot_y = numbers[keep, 7:10], numbers[keep, 10:13], numbers[keep, 13]
    lines.nonnegative(numbers[:, 7:10], keep, "box sizes h, w, l")
    return codes[keep], lines.camera_boxes(hwl, xyz, rot_y, np.flatnonzero(keep))


def read_object_calibration(object_root: str | Path, index: int) -> Calibration:
    """Calibration of object frame ``index`` (object-devkit key names)."""
    return read_calibration(object_paths(object_root, index)["calib"])
