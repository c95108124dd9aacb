"""Per-sequence tables of tracker output, and their KITTI tracking text form.

The runner stacks every frame's :class:`~framework.types.TrackEstimates` into an
:class:`EstimateTable` and writes it as KITTI tracking text (``frame id type truncated occluded
alpha x1 y1 x2 y2 h w l x y z rotation_y score``), which the KITTI devkit and TrackEval read too.
Evaluation reads these files back, so ``python -m framework.evaluation <run dir>`` re-scores a
run without re-running the tracker and gives the same numbers.

Predictions (the 1-second panel) use the same table with ``frame`` = the *target* frame.

The text is the tracker's full estimate (issue 18): a row carries the tracker's centre height and height
where it reported them (``Boxes.z``/``half_height``) and its 2-D image box where it reported one
(``TrackEstimates.bbox2d``, usually the associated detection's), so the files score fairly in the KITTI
devkit and TrackEval. Rows without them keep the flat default (1.7 m high on the ground, 2-D box projected
from the 3-D one). The paper evaluation reads only the bird's-eye-view columns back (:meth:`read_kitti_text`
gives BEV ``boxes``), so its flat-ground boxes stay internal to it and its numbers do not depend on heights.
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
    boxes : BEV boxes (no heights: what the paper evaluation scores)
    score : ``(N,)`` float64 in (0, 1]
    z, half_height : ``(N,)`` float64 centre height and half height [m] of each row, NaN where the
        tracker gave none, or ``None`` when no row has one; written to the text, not evaluated
    bbox2d : ``(N, 4)`` float64 image box x1, y1, x2, y2 [px], NaN rows where the tracker gave none
        (the projection of the 3-D box is written there), or ``None``
    """

    frame: NDArray[np.int64]
    track_id: NDArray[np.int64]
    boxes: Boxes
    score: NDArray[np.float64]
    z: NDArray[np.float64] | None = None
    half_height: NDArray[np.float64] | None = None
    bbox2d: NDArray[np.float64] | None = None

    def __len__(self) -> int:
        return len(self.frame)

    @staticmethod
    def from_estimates(estimates: Iterable[TrackEstimates], horizon: int | None = None) -> EstimateTable:
        """Stack current estimates (``horizon=None``) or the ``horizon``-frame predictions.

        Heights are kept row by row (NaN for the rows of a frame without them) and so are the current
        estimates' 2-D boxes; predictions have none (a detection's image box is not the future frame's).
        """
        frames, ids, bev, scores, heights, boxes2d = [], [], [], [], [], []
        for est in estimates:
            if horizon is None:
                part, box2d = est.boxes, est.bbox2d
                target = est.frame
            elif horizon in est.predicted:
                part, box2d = est.predicted[horizon], None
                target = est.frame + horizon
            else:
                continue
            n = len(est)
            frames.append(np.full(n, target, np.int64))
            ids.append(est.track_id)
            bev.append(part.bev)  # rows of checked records: BEV only is what the paper evaluation scores
            scores.append(est.score)
            heights.append((part.z, part.half_height) if part.has_height else None)
            boxes2d.append(box2d)
        if not frames:
            return EstimateTable(np.zeros(0, np.int64), np.zeros(0, np.int64), Boxes.empty(), np.zeros(0))
        z = half_height = bbox2d = None
        if any(h is not None for h in heights):
            unknown = [np.full(len(f), np.nan) for f in frames]
            z = np.concatenate([u if h is None else h[0] for u, h in zip(unknown, heights, strict=True)])
            half_height = np.concatenate([u if h is None else h[1] for u, h in zip(unknown, heights, strict=True)])
        if any(b is not None for b in boxes2d):
            bbox2d = np.concatenate([np.full((len(f), 4), np.nan) if b is None else b
                                     for f, b in zip(frames, boxes2d, strict=True)])
        return EstimateTable(np.concatenate(frames), np.concatenate(ids), Boxes.trusted(np.concatenate(bev)),
                             np.concatenate(scores), z, half_height, bbox2d)

    def rows_of_frame(self, frame: int) -> NDArray[np.int64]:
        """Row indices of ``frame`` (the table is sorted by frame when read from a file)."""
        return np.flatnonzero(self.frame == frame)

    def camera_columns(self, calibration: Calibration) -> tuple[dict[str, NDArray], NDArray]:
        """KITTI camera fields of every row and its clipped 2-D box (``-1`` where it cannot be projected).

        Rows with heights use them, the others the flat default; rows with a 2-D box use it, the others
        the projection of their 3-D box.
        """
        cam = bev_to_camera(self.boxes)
        bbox, ok = project_to_image(self.boxes, calibration.P2)
        if self.z is not None and self.half_height is not None:
            known = np.isfinite(self.z) & np.isfinite(self.half_height)
            if known.any():
                tall = Boxes.trusted(self.boxes.bev[known], self.z[known], self.half_height[known])
                for key, value in bev_to_camera(tall).items():
                    cam[key][known] = value
                bbox[known], ok[known] = project_to_image(tall, calibration.P2)
        if self.bbox2d is not None:
            given = np.isfinite(self.bbox2d).all(axis=1)
            bbox[given], ok[given] = self.bbox2d[given], True
        width, height = calibration.image_size
        bbox = np.where(ok[:, None], bbox, -1.0)
        bbox[ok] = np.clip(bbox[ok], [0, 0, 0, 0], [width - 1, height - 1, width - 1, height - 1])
        return cam, bbox

    def to_kitti_text(self, path: Path, calibration: Calibration) -> None:
        """Write the table atomically as KITTI tracking text with scores."""
        cam, bbox = self.camera_columns(calibration)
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
        # BEV boxes only: the paper evaluation scores flat-ground boxes; heights and 2-D boxes kept beside.
        return EstimateTable(frame, track_id, Boxes(boxes.bev), score, boxes.z, boxes.half_height, a[:, 5:9])
