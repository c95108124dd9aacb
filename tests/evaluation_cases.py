"""Small hand-built evaluation cases shared by the evaluation and report tests.

A camera matrix of KITTI's, BEV car boxes, ground truth with a 2-D box tall enough to be scored, and
estimate tables from rows: what the golden tests of :mod:`framework.evaluation` and the report tests
build their scenes from. (Importable as ``evaluation_cases``: ``tests/`` holds the root conftest, which
pytest puts on ``sys.path``.)
"""

from __future__ import annotations

import numpy as np

from framework.estimates import EstimateTable
from framework.ground_truth import CAR, GroundTruth
from framework.types import Boxes, Calibration

P2 = np.array([[721.5377, 0.0, 609.5593, 44.85728], [0.0, 721.5377, 172.854, 0.2163791], [0.0, 0.0, 1.0, 0.002745884]])
CALIB = Calibration(P2=P2, R0_rect=np.eye(3), Tr_velo_to_cam=np.eye(3, 4), Tr_imu_to_velo=np.eye(3, 4))


def car(x: float, y: float, heading: float = 0.0) -> list[float]:
    """A 4 × 1.8 m car's BEV box (x, y, heading, half length, half width)."""
    return [x, y, heading, 2.0, 0.9]


def ground_truth(frame: int, ids: list[int], boxes: list[list[float]], categories: list[int] | None = None,
                 heights_px: list[float] | None = None, bbox2d: list[list[float]] | None = None) -> GroundTruth:
    """Labels of one frame; by default every object a Car with a 60 px tall image box (scored)."""
    n = len(ids)
    categories = categories or [CAR] * n
    if bbox2d is None:
        heights_px = heights_px or [60.0] * n
        bbox2d = [[500.0, 150.0, 600.0, 150.0 + h] for h in heights_px]
    return GroundTruth(frame, np.array(ids), np.array(categories), np.zeros(n), np.zeros(n, np.int64),
                       np.array(bbox2d, dtype=float).reshape(n, 4), Boxes(np.array(boxes, dtype=float).reshape(n, 5)))


def table(rows: list[tuple[int, int, list[float], float]]) -> EstimateTable:
    """An estimate table from ``(frame, track id, BEV box, score)`` rows."""
    frames, ids, boxes, scores = zip(*rows, strict=True)
    return EstimateTable(np.array(frames), np.array(ids), Boxes(np.array(boxes)), np.array(scores))
