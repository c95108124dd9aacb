"""Matching of 2-D detections to labelled cars by image IoU (the KITTI detection rule).

Used by the calibration (:mod:`plugins.detectors.mono3d.calibrate`: which detections are cars,
on scenes 10-20) and by the detector's diagnostic oracle mode (``detector.oracle``: which label's
true range and heading replace a detection's estimate).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from framework.api import CAR, DONTCARE, VAN, GroundTruth

FloatArray = NDArray[np.float64]

#: Image IoU for a detection to count as matched to a labelled car.
MATCH_IOU = 0.5
#: Fraction of a detection's area inside a DontCare box for an unmatched detection to be ignored.
DONTCARE_COVER = 0.5


def image_iou(a: FloatArray, b: FloatArray) -> FloatArray:
    """``(N, M)`` IoU of image boxes ``a (N, 4)`` and ``b (M, 4)`` (x1, y1, x2, y2)."""
    x1 = np.maximum(a[:, None, 0], b[None, :, 0])
    y1 = np.maximum(a[:, None, 1], b[None, :, 1])
    x2 = np.minimum(a[:, None, 2], b[None, :, 2])
    y2 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


def _covered(a: FloatArray, b: FloatArray) -> FloatArray:
    """``(N, M)`` fraction of each box of ``a`` inside each box of ``b``."""
    x1 = np.maximum(a[:, None, 0], b[None, :, 0])
    y1 = np.maximum(a[:, None, 1], b[None, :, 1])
    x2 = np.minimum(a[:, None, 2], b[None, :, 2])
    y2 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
    area = np.maximum((a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1]), 1e-9)
    return inter / area[:, None]


def match_frame(bbox2d: FloatArray, score: FloatArray, gt: GroundTruth | None) -> tuple[NDArray[np.int64], NDArray]:
    """Match one frame's detections to its labelled Car/Van image boxes.

    Returns ``match (N,)`` (row of ``gt`` or −1) and ``ignored (N,)`` (unmatched and ≥ 50 % inside a
    DontCare region). Greedy in descending score, IoU ≥ :data:`MATCH_IOU`, one-to-one.
    """
    n = len(score)
    match = np.full(n, -1, np.int64)
    if gt is None or not len(gt) or not n:
        return match, np.zeros(n, bool)
    cars = np.flatnonzero(np.isin(gt.category, [CAR, VAN]))
    if len(cars):
        iou = image_iou(bbox2d, gt.bbox2d[cars])
        free = np.ones(len(cars), bool)
        for k in np.argsort(-score, kind="stable"):
            cand = np.where(free, iou[k], -1.0)
            j = int(np.argmax(cand))
            if cand[j] >= MATCH_IOU:
                free[j] = False
                match[k] = cars[j]
    dontcare = gt.bbox2d[gt.category == DONTCARE]
    ignored = np.zeros(n, bool)
    if len(dontcare):
        ignored = (match < 0) & (_covered(bbox2d, dontcare).max(axis=1) >= DONTCARE_COVER)
    return match, ignored
