"""KITTI tracking labels as a record: :class:`GroundTruth` and the category codes.

Why apart from :mod:`framework.types`: ground truth is the evaluation's input, never a plugin's (detectors and
trackers never see labels), so the per-frame plugin records and the label record are two vocabularies.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from framework.columns import frozen_column, read_only
from framework.errors import RecordError
from framework.types import Boxes, FloatArray, IntArray

#: Ground-truth categories (:attr:`GroundTruth.category`).
CATEGORY_CODES = {"Car": 0, "Van": 1, "Truck": 2, "Pedestrian": 3, "Person_sitting": 4, "Cyclist": 5,
                  "Tram": 6, "Misc": 7, "DontCare": 8}
CAR, VAN, DONTCARE = CATEGORY_CODES["Car"], CATEGORY_CODES["Van"], CATEGORY_CODES["DontCare"]


@dataclass(frozen=True, slots=True)
class GroundTruth:
    """KITTI tracking labels of one frame (all categories, DontCare included).

    Attributes
    ----------
    frame
        Frame index.
    track_id
        ``(N,)`` int64; -1 for DontCare regions.
    category
        ``(N,)`` int8 codes from :data:`CATEGORY_CODES`.
    truncated, occluded
        ``(N,)`` KITTI truncation (float) and occlusion level (int, 0..3).
    bbox2d
        ``(N, 4)`` image box x1, y1, x2, y2 [px] in camera 2.
    boxes
        BEV boxes (meaningless rows for DontCare, which have no 3-D box).
    """

    frame: int
    track_id: IntArray
    category: NDArray[np.int8]
    truncated: FloatArray
    occluded: IntArray
    bbox2d: FloatArray
    boxes: Boxes

    def __post_init__(self) -> None:
        object.__setattr__(self, "track_id", frozen_column(self.track_id, np.int64, "track_id"))
        object.__setattr__(self, "category", frozen_column(self.category, np.int8, "category"))
        object.__setattr__(self, "truncated", frozen_column(self.truncated, np.float64, "truncated"))
        object.__setattr__(self, "occluded", frozen_column(self.occluded, np.int64, "occluded"))
        object.__setattr__(self, "bbox2d", frozen_column(self.bbox2d, np.float64, "bbox2d", (4,)))
        n = len(self.track_id)
        for name in ("category", "truncated", "occluded", "bbox2d", "boxes"):
            if len(getattr(self, name)) != n:
                raise RecordError(f"ground truth {name} has {len(getattr(self, name))} rows, expected {n}")

    def __len__(self) -> int:
        return len(self.track_id)

    @classmethod
    def trusted(cls, frame: int, track_id: IntArray, category: NDArray[np.int8], truncated: FloatArray,
                occluded: IntArray, bbox2d: FloatArray, boxes: Boxes) -> GroundTruth:
        """Ground truth around rows of arrays already checked as a whole (a label file's columns, another
        record's rows): not copied or checked again, only made read-only. A file of 1,000 frames is then
        checked once, not once per frame."""
        out = object.__new__(cls)
        for name, value in (("track_id", track_id), ("category", category), ("truncated", truncated),
                            ("occluded", occluded), ("bbox2d", bbox2d)):
            object.__setattr__(out, name, read_only(value))
        object.__setattr__(out, "frame", frame)
        object.__setattr__(out, "boxes", boxes)
        return out

    def take(self, index: NDArray) -> GroundTruth:
        """The rows ``index`` (rows of checked ground truth: not checked again)."""
        return GroundTruth.trusted(self.frame, self.track_id[index], self.category[index], self.truncated[index],
                           self.occluded[index], self.bbox2d[index], self.boxes.take(index))
