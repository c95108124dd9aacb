"""The tracking part of ``mode=lidar_check``: simulated vs real sweeps of sequence 0000, on a handful of frames."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from framework.kitti.layout import default_root
from framework.lidar.tracking_check import (
    HELD_OUT_FRAMES,
    TUNING_FRAMES,
    compare_tracking,
    held_out_passed,
    tracking_check,
)
from framework.lidar.tracking_stats import TrackingMeasurer, footprint_distance, frames_with_real_sweeps, real_sweeps

ROOT = default_root()
#: Three tuning and three held-out frames (frames 90 and 120 have labelled cars for the AP rows).
FRAMES = [10, 40, 70, 90, 120, 150]
COLUMNS = ["statistic", "frames", "n", "real", "simulated", "ratio", "difference", "tolerance", "passed"]

pytestmark = pytest.mark.skipif(len(frames_with_real_sweeps(ROOT, FRAMES)) < len(FRAMES),
                                reason="the embedded real sweeps of sequence 0000 are missing")


@pytest.fixture(scope="module")
def measurer() -> TrackingMeasurer:
    return TrackingMeasurer(ROOT)


@pytest.fixture(scope="module")
def real_vs_real(measurer: TrackingMeasurer) -> pd.DataFrame:
    real = real_sweeps(ROOT)
    table, _ = compare_tracking(ROOT, frames=FRAMES, real=real, simulated=real, measurer=measurer)
    return table


def test_table_structure(real_vs_real: pd.DataFrame) -> None:
    table = real_vs_real
    assert list(table.columns) == COLUMNS
    assert list(dict.fromkeys(table["frames"])) == ["held-out", "tuning", "all"]
    per_split = [list(table[table["frames"] == s]["statistic"].str.replace(r" \(\d+ tracks?\)", "", regex=True))
                 for s in ("held-out", "tuning", "all")]
    assert per_split[0] == per_split[1] == per_split[2]  # every statistic three times, in the same order
    names = " | ".join(per_split[0])
    for expected in ("points per sweep", "points in rings 0-3", "points at 40-80 m", "points per vehicle at 10-20 m",
                     "fraction of vehicles with >= 10 points", "fraction of vehicles with >= 50 points",
                     "ground under vehicles", "occlusion image", "tile visibility", "false segments per frame",
                     "voxeljones BEV AP moderate, IoU 0.5", "voxeljones BEV AP moderate, IoU 0.7",
                     "voxeljones false positives per frame"):
        assert expected in names, expected
    assert (table["tolerance"].str.len() > 0).all()
    held = table[table["frames"] == "held-out"]
    assert held[held["statistic"] == "points per sweep (per frame)"]["n"].item() == 3
    assert table[table["frames"] == "all"]["n"].max() > 0


def test_real_against_itself_has_no_differences_and_passes(real_vs_real: pd.DataFrame) -> None:
    tested = real_vs_real[~real_vs_real["tolerance"].str.contains("no data")]
    assert len(tested) > 0.7 * len(real_vs_real)
    assert np.allclose(tested["difference"], 0.0)
    ratios = tested["ratio"].dropna()
    assert np.allclose(ratios, 1.0)
    assert tested["passed"].all()
    assert held_out_passed(real_vs_real)


def test_half_the_points_dropped_on_held_out_frames_fails_there(measurer: TrackingMeasurer) -> None:
    real = real_sweeps(ROOT)

    def broken(frame: int) -> np.ndarray:
        points = real(frame)
        return points[::2] if frame in HELD_OUT_FRAMES else points  # half the points, KITTI order kept

    table, _ = compare_tracking(ROOT, frames=FRAMES, real=real, simulated=broken, measurer=measurer)
    assert not held_out_passed(table)
    row = table[(table["frames"] == "held-out") & (table["statistic"] == "points per sweep (per frame)")]
    assert not row["passed"].item()
    assert row["ratio"].item() == pytest.approx(0.5, abs=0.01)
    tuning = table[table["frames"] == "tuning"]
    assert tuning["passed"].all() and np.allclose(tuning["difference"].fillna(0.0), 0.0)
    assert set(FRAMES) & set(TUNING_FRAMES)


def test_footprint_distance() -> None:
    box = np.array([[10.0, 0.0, np.pi / 2, 2.0, 1.0]])  # 4 m along y, 2 m along x
    d = footprint_distance(np.array([[10.0, 0.0], [10.0, 3.0], [12.0, 0.0]]), box)
    assert d[:, 0] == pytest.approx([0.0, 1.0, 1.0])


def test_tracking_check_writes_report_and_pictures(tmp_path: Path, measurer: TrackingMeasurer) -> None:
    """The default simulated provider, two frames (one per split), one picture pair."""
    table, passed = tracking_check(ROOT, tmp_path, frames=[20, 90], pictures=(90,))
    assert isinstance(passed, bool)
    assert passed == held_out_passed(table)
    text = (tmp_path / "tracking_check.md").read_text()
    assert "Held-out frames" in text and "Tuning frames" in text
    assert pd.read_csv(tmp_path / "tracking_check.csv").shape == table.shape
    for name in ("tracking_0000_000090_bev.png", "tracking_0000_000090_range.png", "tracking_check_frames.csv",
                 "tracking_check_vehicles.csv"):
        assert (tmp_path / name).stat().st_size > 0


def test_voxeljones_constants_match_the_detector_table() -> None:
    """The check's VoxelJones region and reporting threshold are its own constants (framework code imports
    no plugin), kept equal to the detector table's and the detector check's so their numbers mean the same."""
    from framework.lidar import tracking_stats
    from plugins.detectors.voxeljones import check, table

    assert tracking_stats.VOXELJONES_VIEW == table.VIEW
    assert tracking_stats.REPORT_PROBABILITY == check.REPORT_PROBABILITY
