"""Per-sequence tables of tracker output, and their KITTI tracking text form.

The runner stacks every frame's :class:`~framework.types.TrackEstimates` into an
:class:`EstimateTable` and writes it as KITTI tracking text (``frame id type truncated occluded
alpha x1 y1 x2 y2 h w l x y z rotation_y score``), which the KITTI devkit and TrackEval read too.
Evaluation reads these files back, so ``python -m framework.evaluation <run dir>`` re-scores a
run without re-running the tracker and gives the same numbers.

Predictions (the 1-second panel) use the same table with ``frame`` = the *target* frame.
"""

from __future__ import annotations

import io
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from framework.geometry.bev import bev_to_camera, project_to_image
from framework.io import atomic_write_text
from framework.kitti.labels import LABEL_COLUMNS
from framework.kitti.parsing import MAX_FRAME, read_text, split_lines
from framework.types import Boxes, Calibration, TrackEstimates

N_COLUMNS = 18
ROW_FORMAT = "%d %d Car 0 0 %.6f %.2f %.2f %.2f %.2f %.6f %.6f %.6f %.6f %.6f %.6f %.6f %.8f"


@dataclass(frozen=True, slots=True)
class EstimateTable:
    """All estimates of one sequence, one row per (frame, track).

    Attributes
    ----------
    frame, track_id : ``(N,)`` int64
    boxes : BEV boxes (heights optional)
    score : ``(N,)`` float64 in (0, 1]
    """

    frame: NDArray[np.int64]
    track_id: NDArray[np.int64]
    boxes: Boxes
    score: NDArray[np.float64]

    def __len__(self) -> int:
        return len(self.frame)

    @staticmethod
    def from_estimates(estimates: Iterable[TrackEstimates], horizon: int | None = None) -> EstimateTable:
        """Stack current estimates (``horizon=None``) or the ``horizon``-frame predictions."""
        frames, ids, boxes, scores = [], [], [], []
        for est in estimates:
            if horizon is None:
                part = est.boxes
                target = est.frame
            elif horizon in est.predicted:
                part = est.predicted[horizon]
                target = est.frame + horizon
            else:
                continue
            frames.append(np.full(len(est), target, np.int64))
            ids.append(est.track_id)
            # Rows of checked records; heights are not evaluated (SPEC §2.3 uses 1.7 m on the ground).
            boxes.append(Boxes.trusted(part.bev))
            scores.append(est.score)
        if not frames:
            return EstimateTable(np.zeros(0, np.int64), np.zeros(0, np.int64), Boxes.empty(), np.zeros(0))
        return EstimateTable(np.concatenate(frames), np.concatenate(ids), Boxes.concatenate(boxes),
                             np.concatenate(scores))

    def rows_of_frame(self, frame: int) -> NDArray[np.int64]:
        """Row indices of ``frame`` (the table is sorted by frame when read from a file)."""
        return np.flatnonzero(self.frame == frame)

    def to_kitti_text(self, path: Path, calibration: Calibration) -> None:
        """Write the table atomically as KITTI tracking text with scores."""
        cam = bev_to_camera(self.boxes)
        bbox, ok = project_to_image(self.boxes, calibration.P2)
        width, height = calibration.image_size
        bbox = np.where(ok[:, None], bbox, -1.0)
        bbox[ok] = np.clip(bbox[ok], [0, 0, 0, 0], [width - 1, height - 1, width - 1, height - 1])
        order = np.lexsort((self.track_id, self.frame))
        columns = np.column_stack([self.frame, self.track_id, cam["alpha"], bbox, cam["hwl"], cam["xyz"],
                                   cam["rotation_y"], self.score])[order]
        buffer = io.StringIO()
        np.savetxt(buffer, columns, fmt=ROW_FORMAT)
        atomic_write_text(path, buffer.getvalue())

    @staticmethod
    def read_kitti_text(path: Path) -> EstimateTable:
        """Read a table written by :meth:`to_kitti_text` (or any KITTI tracking result file with scores).

        Raises
        ------
        InputError
            Missing file, a line without 18 columns, a non-number or NaN/inf, a frame that is not an
            integer in 0..MAX_FRAME, a non-integer track id, negative box sizes or a score outside
            (0, 1] (each message names the file and line).
        """
        path = Path(path)
        lines = split_lines(path, read_text(path), (N_COLUMNS,), LABEL_COLUMNS,
                            f"{N_COLUMNS} space-separated KITTI tracking columns ending with a score",
                            allow_empty=True)
        a = lines.floats([0, 1, *range(3, N_COLUMNS)]).reshape(-1, N_COLUMNS - 1)
        frame = lines.integers(a[:, 0], 0, minimum=0, maximum=MAX_FRAME)
        track_id = lines.integers(a[:, 1], 1)
        lines.nonnegative(a[:, 9:12], None, "box sizes h, w, l")
        boxes = lines.camera_boxes(a[:, 9:12], a[:, 12:15], a[:, 15])
        score = a[:, 16]
        bad = np.flatnonzero((score <= 0) | (score > 1))
        if len(bad):
            raise lines.error(int(bad[0]), f"expected a score in (0, 1], got {score[bad[0]]}")
        return EstimateTable(frame, track_id, Boxes(boxes.bev), score)
