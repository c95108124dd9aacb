"""Six real KITTI object sweeps vs their simulated twins (the issue's acceptance comparison)."""

from __future__ import annotations

from pathlib import Path

import pytest

from framework.lidar.simulator import SimulatorParams
from framework.lidar.validation import compare, lidar_check

OBJECT_ROOT = Path(__file__).resolve().parents[2] / "data" / "kitti_object"


def test_six_frame_comparison_within_tolerance(tmp_path: Path) -> None:
    table, passed = lidar_check(OBJECT_ROOT, tmp_path)
    failing = table[~table["passed"]]
    assert passed, "statistics out of tolerance:\n" + failing.to_string()
    assert len(table) >= 25
    for name in ("lidar_check.md", "lidar_check.csv", "object_000000_bev.png", "object_000000_range.png"):
        assert (tmp_path / name).stat().st_size > 0


@pytest.mark.parametrize("change", [{"clutter_density": 0.0}, {"detect_range": 40.0}])
def test_comparison_fails_for_a_wrong_simulator(change: dict) -> None:
    table, _, _ = compare(OBJECT_ROOT, SimulatorParams(**change), frames=(1, 4))
    assert not table["passed"].all()
