"""The detector table: BT630 measured on all eight real object frames and on held-out simulated frames."""

from __future__ import annotations

from pathlib import Path

from framework.kitti.layout import default_root
from plugins.detectors.voxeljones.table import write_detector_table


def test_detector_table_measures_bt630_on_real_and_simulated_frames(tmp_path: Path) -> None:
    table = write_detector_table(tmp_path, default_root().parent / "kitti_object", default_root(),
                                 {"BT630": "bt630"}, step=400, cache_dir=tmp_path / "cache")
    real = table[table["data"].str.contains("real KITTI object frames")].iloc[0]
    simulated = table[table["data"].str.contains("STAND-IN")].iloc[0]
    assert real["frames"] == 8 and simulated["frames"] >= 10
    # The row names the set: all eight object frames, all in BT630's split, 000134 cut to the camera's view
    assert real["data"] == ("8 real KITTI object frames (all in BT630's training split; 000134 cut to the "
                            "camera's field of view)")
    # All eight real frames are in BT630's training split and it finds their scored cars (detector_check):
    # the hard AP at IoU 0.7 cannot be zero.
    assert real["ap_hard"] > 0
    assert 0 <= simulated["ap_moderate"] <= 100
    assert (tmp_path / "detector_table.md").read_text().count("|") > 20
