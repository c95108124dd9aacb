"""Lidar simulator: determinism, occlusion, the ground ring pattern, the cache and the sources."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from framework.errors import ConfigError, InputError
from framework.kitti.layout import default_root
from framework.lidar import scene as sc
from framework.lidar.cache import LidarCache
from framework.lidar.raycast import BOX, PRIM_COLUMNS
from framework.lidar.sensor import SensorParams, rings_by_elevation
from framework.lidar.simulator import SimulatorParams, cast, simulate_object_frame, simulate_tracking_frame
from framework.lidar.sources import source_for

OBJECT_ROOT = Path(__file__).resolve().parents[2] / "data" / "kitti_object"


def _flat_ground(sensor: SensorParams) -> np.ndarray:
    params = sc.SceneParams(ground_roughness=0.0, ground_slope=0.0)
    ground = sc.ground_row(0, 0, sensor, params, np.eye(4))
    ground[0] = -sensor.mount_height  # no per-scene offset
    return ground


def _ideal(sensor: SensorParams | None = None) -> SimulatorParams:
    """No ego body, no losses, no noise: pure geometry."""
    sensor = sensor or SensorParams(ego_boxes=())
    return SimulatorParams(sensor=sensor, random_loss=0.0, detect_range=1e5, range_noise=0.0)


def test_object_frame_is_deterministic_byte_for_byte() -> None:
    a = simulate_object_frame(OBJECT_ROOT, 1)
    b = simulate_object_frame(OBJECT_ROOT, 1)
    assert a.dtype == np.float32 and a.shape[1] == 4 and len(a) > 10_000
    assert a.tobytes() == b.tobytes()
    assert a[:, 3].min() >= 0.0 and a[:, 3].max() <= 1.0
    other = simulate_object_frame(OBJECT_ROOT, 1, SimulatorParams(seed=1))
    assert other.tobytes() != a.tobytes()


def test_tracking_frame_is_deterministic() -> None:
    a = simulate_tracking_frame(default_root(), 0, 5)
    b = simulate_tracking_frame(default_root(), 0, 5)
    assert a.tobytes() == b.tobytes() and len(a) > 10_000


def test_box_behind_a_box_gets_no_points() -> None:
    params = _ideal()
    front = [BOX, 10.0, 0.0, 0.0, 0.0, 0.5, 2.0, 2.0, 0.5, 0.0, 0, 1, 0.0, 0.0]
    back = [BOX, 20.0, 0.0, 0.0, 0.0, 0.5, 1.0, 1.0, 0.5, 0.0, 1, 1, 0.0, 0.0]  # inside the front box's shadow
    prims = np.array([front, back], dtype=np.float64).reshape(-1, PRIM_COLUMNS)
    _, ids = cast(sc.Scene(prims, _flat_ground(params.sensor)), params, 3, with_ids=True)
    assert (ids == 0).sum() > 100
    assert (ids == 1).sum() == 0
    # alone, the back box is seen
    _, alone = cast(sc.Scene(prims[1:], _flat_ground(params.sensor)), params, 3, with_ids=True)
    assert (alone == 0).sum() > 20


def test_ground_only_ring_pattern() -> None:
    params = _ideal()
    sensor = params.sensor
    points = cast(sc.Scene(np.zeros((0, PRIM_COLUMNS)), _flat_ground(sensor)), params, 0)
    rings = rings_by_elevation(points, sensor)
    elevations = sensor.elevations()
    n_columns = len(sensor.azimuths())
    below = elevations < -math.atan(sensor.mount_height / sensor.max_range)
    counts = np.bincount(rings, minlength=sensor.n_lasers)
    assert (counts[below] == n_columns).all()  # every downward beam hits the ground
    assert (counts[~below] == 0).all()  # upward beams see nothing in an empty world
    ground_range = np.hypot(points[:, 0], points[:, 1])
    for ring in (40, 63):
        expected = sensor.mount_height / math.tan(-elevations[ring])
        np.testing.assert_allclose(ground_range[rings == ring], expected, rtol=1e-6)
    # KITTI's lowest laser meets the road about 4 m out (3.7 m with the nominal -24.9°)
    assert 3.6 < sensor.mount_height / math.tan(-elevations[63]) < 4.1
    np.testing.assert_allclose(points[:, 2], -sensor.mount_height, atol=1e-4)


def test_ego_body_hides_the_lowest_lasers_ahead() -> None:
    params = SimulatorParams(random_loss=0.0, detect_range=1e5)
    prims = sc.ego_primitives(params.sensor)
    points = cast(sc.Scene(prims, _flat_ground(params.sensor)), params, 0)
    rings = rings_by_elevation(points, params.sensor)
    ahead = np.abs(np.arctan2(points[:, 1], points[:, 0])) < np.radians(5)
    assert not (ahead & (rings == 63)).any()
    assert (ahead & (rings == 40)).any()


def test_settings_hash_tracks_every_setting() -> None:
    base = SimulatorParams()
    assert base.settings_hash() == SimulatorParams().settings_hash()
    for change in ({"seed": 1}, {"range_noise": 0.03}, {"version": "x"}):
        assert dataclasses.replace(base, **change).settings_hash() != base.settings_hash()
    moved = dataclasses.replace(base, sensor=dataclasses.replace(base.sensor, mount_height=1.8))
    assert moved.settings_hash() != base.settings_hash()


def test_cache_hit_returns_identical_bytes_without_simulating(tmp_path: Path) -> None:
    first = LidarCache(tmp_path)
    a = first.sweep(default_root(), 0, 3)
    assert first.simulated == 1
    path = first.path(0, 3)
    assert path == tmp_path / SimulatorParams().cache_key() / "0000" / "000003.bin"
    assert path.read_bytes() == a.astype("<f4").tobytes()
    second = LidarCache(tmp_path)
    b = second.sweep(default_root(), 0, 3)
    assert second.simulated == 0
    assert a.tobytes() == b.tobytes()
    source = source_for("simulated", default_root(), tmp_path)
    assert source.is_stand_in
    assert source.sweep(0, 3).tobytes() == a.tobytes()


def test_real_source_missing_file_names_it(tmp_path: Path) -> None:
    source = source_for("real", tmp_path, tmp_path / "cache")
    assert not source.is_stand_in
    with pytest.raises(InputError, match=r"training/velodyne/0004/000017\.bin"):
        source.sweep(4, 17)


def test_real_source_reads_the_file(tmp_path: Path) -> None:
    points = np.arange(40, dtype=np.float32).reshape(10, 4)
    path = tmp_path / "training" / "velodyne" / "0002" / "000001.bin"
    path.parent.mkdir(parents=True)
    points.tofile(path)
    np.testing.assert_array_equal(source_for("real", tmp_path, tmp_path).sweep(2, 1), points)


def test_none_source_and_unknown_setting(tmp_path: Path) -> None:
    assert source_for("none", tmp_path, tmp_path).sweep(0, 0) is None
    with pytest.raises(ConfigError, match=r"^dataset\.lidar: expected auto"):
        source_for("fake", tmp_path, tmp_path)  # type: ignore[arg-type]
