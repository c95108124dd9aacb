"""KITTI text of tracker estimates (issue 18): the tracker's heights and 2-D boxes where given, flat elsewhere.

The paper evaluation must not see any of it: reading the file back gives BEV boxes only.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from framework.estimates import EstimateTable
from framework.kitti.calib import read_calibration
from framework.types import Boxes, TrackEstimates

CALIB = Path(__file__).resolve().parents[2] / "data" / "kitti" / "training" / "calib" / "0000.txt"
BEV = np.array([[15.0, 1.0, 0.3, 2.0, 0.8]])


def columns(path: Path) -> np.ndarray:
    return np.array([line.split()[3:] for line in path.read_text().splitlines()], float)  # from "truncated"


def test_rows_carry_heights_and_image_boxes_where_the_tracker_gave_them(tmp_path: Path) -> None:
    tall = Boxes(BEV, np.array([-0.5]), np.array([0.9]))
    estimates = [
        TrackEstimates(0, np.array([1]), tall, np.array([0.9]), {2: tall}, np.array([[100.0, 120, 180, 200]])),
        TrackEstimates(1, np.array([1]), Boxes(BEV), np.array([0.8]), {2: Boxes(BEV)}),
        TrackEstimates.empty(2),
    ]
    calibration = read_calibration(CALIB)
    EstimateTable.from_estimates(estimates).to_kitti_text(tmp_path / "est.txt", calibration)
    EstimateTable.from_estimates(estimates, horizon=2).to_kitti_text(tmp_path / "pred.txt", calibration)
    est, pred = columns(tmp_path / "est.txt"), columns(tmp_path / "pred.txt")
    # columns: truncated occluded alpha x1 y1 x2 y2 h w l x y z ry score
    assert est[0, 3:7].tolist() == [100, 120, 180, 200]
    assert est[0, 7] == 1.8 and est[0, 11] == 1.4          # h = 2·0.9, bottom y = -(z - h/2) = 1.4 (y down)
    assert est[1, 7] == 1.7 and est[1, 11] == 1.65         # BEV only: the flat default
    assert est[1, 3:7].tolist() != [100, 120, 180, 200]    # and its projected box
    assert pred[0, 7] == 1.8 and pred[0, 3:7].tolist() != [100, 120, 180, 200]  # predictions: projected
    back = EstimateTable.read_kitti_text(tmp_path / "est.txt")
    assert not back.boxes.has_height                        # the paper evaluation reads BEV only
    np.testing.assert_allclose(back.boxes.bev, np.vstack([BEV, BEV]), atol=1e-6)
    assert back.bbox2d[0].tolist() == [100, 120, 180, 200]
    back.to_kitti_text(tmp_path / "again.txt", calibration)
    assert (tmp_path / "again.txt").read_text() == (tmp_path / "est.txt").read_text()


def test_bev_only_tables_write_what_they_wrote_before(tmp_path: Path) -> None:
    """No heights, no boxes: h 1.7 on flat ground 1.65 m below the camera and the projected box, as before."""
    estimates = [TrackEstimates(k, np.array([1]), Boxes(BEV), np.array([0.5])) for k in range(2)]
    table = EstimateTable.from_estimates(estimates)
    assert table.z is None and table.bbox2d is None
    table.to_kitti_text(tmp_path / "flat.txt", read_calibration(CALIB))
    rows = columns(tmp_path / "flat.txt")
    assert (rows[:, 7] == 1.7).all() and (rows[:, 11] == 1.65).all()
