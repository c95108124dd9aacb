"""The data ``mono3d``'s constants are fitted on: RRC detections of scenes 10–20 matched to their labels.

Data: the embedded real RRC 2-D car detections and the real tracking labels of sequences 10–20.
Each frame's detections are matched one-to-one to the labelled Car and Van image boxes, greedily
in descending score with image IoU ≥ 0.5 (the KITTI detection rule; a second detection of one car
is a false positive). A detection left unmatched that lies mostly (≥ 50 % of its area) inside a
DontCare region is *ignored* (often a real but unlabelled far car), not counted as false.

Why a module of its own: the fits (:mod:`.calibrate`) and the held-out error report
(:mod:`.error_report`) read the same matched detections; what a match is lives here once.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from framework.kitti.calib import read_calibration
from framework.kitti.detections import read_2d_detections
from framework.kitti.labels import read_tracking_labels
from framework.kitti.layout import KittiTrackingRoot, default_root
from plugins.detectors.mono3d.geometry import boxes_to_bev, height_bev, truncation
from plugins.detectors.mono3d.matching import match_frame

FloatArray = NDArray[np.float64]

#: Sequences the constants are fitted on; 0–9 are the evaluated scenes and are never used.
FIT_SEQUENCES: tuple[int, ...] = tuple(range(10, 21))


@dataclass(frozen=True)
class MatchedDetections:
    """Every detection of the fitting sequences with its match (row-aligned columns)."""

    sequence: NDArray[np.int64]
    score: FloatArray
    bbox2d: FloatArray
    positive: NDArray[np.bool_]
    ignored: NDArray[np.bool_]
    xy: FloatArray  #: mono3d centre with centre_offset = 0 (the bottom-edge ground point), flat ground
    valid: NDArray[np.bool_]  #: the bottom-edge ray meets the flat ground
    height_xy: FloatArray  #: near-face point of the height range for H = 1 m (NaN without height)
    origin_xy: FloatArray  #: camera-2 centre (BEV): the height point for H is origin + H·(height_xy − origin)
    bottom_cut: NDArray[np.bool_]  #: box cut by the image's bottom edge (:func:`geometry.truncation`)
    side_cut: NDArray[np.bool_]  #: box cut by a side edge
    top_cut: NDArray[np.bool_]  #: box cut by the top edge
    label_xy: FloatArray  #: NaN where unmatched
    label_heading: FloatArray
    label_half_size: FloatArray  #: (N, 3) half length, half width, half height
    label_category: NDArray[np.int64]  #: framework.types category code (Car, Van); -1 where unmatched
    label_track: NDArray[np.int64]  #: sequence·100000 + label track id (one number per labelled car); -1 unmatched

    @property
    def height_ok(self) -> NDArray[np.bool_]:
        """Rows whose pixel height can give a range (box inside the image at top and bottom)."""
        return ~self.bottom_cut & ~self.top_cut & np.isfinite(self.height_xy[:, 0])

    def height_range(self, car_height: float) -> FloatArray:
        """Horizontal distance [m] of the height range's near face for effective car height ``car_height``."""
        p = self.origin_xy + car_height * (self.height_xy - self.origin_xy)
        return np.hypot(p[:, 0], p[:, 1])


def collect(root: str | Path | None = None, sequences: Sequence[int] = FIT_SEQUENCES,
            folder: str | Path | None = None) -> MatchedDetections:
    """Read, match and measure the RRC detections of ``sequences``."""
    tree = KittiTrackingRoot(root or default_root())
    folder = Path(folder) if folder is not None else tree.root / "detections" / "rrc_2d_car"
    cols: dict[str, list[NDArray]] = {k: [] for k in MatchedDetections.__dataclass_fields__}
    for sequence in sequences:
        detections = read_2d_detections(folder / f"{sequence:04d}.txt", (0.0, 1.0))
        labels = read_tracking_labels(tree.label_path(sequence))
        calibration = read_calibration(tree.calib_path(sequence))
        for frame, det in detections.items():
            n = len(det)
            if not n:
                continue
            gt = labels.get(frame)
            match, ignored = match_frame(det.bbox2d, det.score, gt)
            m = boxes_to_bev(det.bbox2d, calibration.P2, 0.0)
            unit = height_bev(det.bbox2d, calibration.P2, 1.0)
            origin = np.broadcast_to(_camera_centre_xy(calibration.P2), (n, 2))
            cut = truncation(det.bbox2d, calibration.image_size)
            label_xy = np.full((n, 2), np.nan)
            heading = np.full(n, np.nan)
            size = np.full((n, 3), np.nan)
            category = np.full(n, -1, np.int64)
            track = np.full(n, -1, np.int64)
            hit = match >= 0
            if hit.any():
                rows = match[hit]
                label_xy[hit] = gt.boxes.bev[rows, :2]
                heading[hit] = gt.boxes.bev[rows, 2]
                size[hit] = np.column_stack([gt.boxes.bev[rows, 3:5], gt.boxes.half_height[rows]])
                category[hit] = gt.category[rows]
                track[hit] = sequence * 100_000 + gt.track_id[rows]
            for key, value in (("sequence", np.full(n, sequence)), ("score", det.score), ("bbox2d", det.bbox2d),
                               ("positive", hit), ("ignored", ignored), ("xy", m.xy), ("valid", m.valid),
                               ("height_xy", unit.bottom[:, :2]), ("origin_xy", origin),
                               ("bottom_cut", cut.bottom), ("side_cut", cut.side), ("top_cut", cut.top),
                               ("label_xy", label_xy), ("label_heading", heading), ("label_half_size", size),
                               ("label_category", category), ("label_track", track)):
                cols[key].append(value)
    return MatchedDetections(**{k: np.concatenate(v) for k, v in cols.items()})


def _camera_centre_xy(P2: FloatArray) -> FloatArray:
    """BEV x-y of the camera-2 centre (where the rays of :func:`geometry.camera_rays` start)."""
    from plugins.detectors.mono3d.geometry import camera_rays

    origin, _ = camera_rays(P2, np.zeros(1), np.zeros(1))
    return origin[:2]
