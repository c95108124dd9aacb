"""Lidar world model of issue 14: kerb band, rear facades, shrubs, volumetric foliage, dropout, the 80 m cut."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from framework.ground_truth import CATEGORY_CODES
from framework.kitti.layout import default_root
from framework.lidar import scene as sc
from framework.lidar import static_world as sw
from framework.lidar.raycast import BOX, DROPOUT, FREE_PATH, PRIM_COLUMNS
from framework.lidar.sensor import SensorParams, in_azimuth_window, rings_by_elevation
from framework.lidar.simulator import SimulatorParams, cast, simulate_tracking_frame
from framework.types import Boxes

#: The world model's new clutter switched off (kerb band, houses behind open stretches, shrubs).
BARE = dataclasses.replace(sc.SceneParams(), edge_coverage=0.0, rear_facade_probability=0.0, shrub_spacing=0.0)


def _ideal() -> SimulatorParams:
    """No ego body, no losses, no noise: pure geometry."""
    return SimulatorParams(sensor=SensorParams(ego_boxes=()), random_loss=0.0, detect_range=1e5, range_noise=0.0)


def _ground(sensor: SensorParams) -> np.ndarray:
    ground = sc.ground_row(0, 0, sensor, sc.SceneParams(ground_roughness=0.0, ground_slope=0.0), np.eye(4))
    ground[0] = -sensor.mount_height
    return ground


def _box(x: float, y: float, hx: float, hy: float, hz: float, *, free_path: float = 0.0, dropout: float = 0.0,
         obj: int = 0) -> list[float]:
    return sc.object_row(BOX, np.array([x, y, 0.0]), 0.0, hx, hy, hz, 0.5, 0.0, obj, sc.CLUTTER, free_path, dropout)


def _bend(n: int = 60) -> np.ndarray:
    """A drive of 60 m straight then a 90° left bend of radius 20 m (world x, y, z)."""
    straight = np.column_stack([np.linspace(0.0, 60.0, n), np.zeros(n), np.zeros(n)])
    a = np.linspace(0.0, np.pi / 2, n)[1:]
    bend = np.column_stack([60.0 + 20.0 * np.sin(a), 20.0 - 20.0 * np.cos(a), np.zeros(n - 1)])
    return np.vstack([straight, bend])


def test_static_world_is_placed_the_same_twice() -> None:
    sensor = SensorParams()
    obstacles = np.array([[30.0, 5.0, 0.0, 2.0, 0.9]])
    sight = sw.sight_segments(np.array([[0.0, 0.0]]), obstacles[:, :2])
    a = sw.build_static_world(_bend(), obstacles, 0, 7, sensor, 1.0, sight, sc.SceneParams())
    b = sw.build_static_world(_bend(), obstacles, 0, 7, sensor, 1.0, sight, sc.SceneParams())
    assert a.shape[1] == PRIM_COLUMNS and len(a) > 200
    assert a.tobytes() == b.tobytes()
    other = sw.build_static_world(_bend(), obstacles, 1, 7, sensor, 1.0, sight, sc.SceneParams())
    assert other.tobytes() != a.tobytes()
    # the new kinds are there: foliage volumes (hedges, shrubs, crowns) and see-through fences
    assert (a[:, FREE_PATH] > 0).sum() > 20 and (a[:, 9] == sc.SceneParams().fence_transmission).sum() > 3
    # and nothing at all without clutter
    assert len(sw.build_static_world(_bend(), obstacles, 0, 7, sensor, 0.0, sight, sc.SceneParams())) == 0


def test_kerb_band_shrubs_and_facades_only_add_to_the_old_world() -> None:
    """They draw from their own random streams: switching them off leaves the rest of the world as it was."""
    sensor = SensorParams()
    full = sw.build_static_world(_bend(), np.zeros((0, 5)), 0, 3, sensor, 1.0, None, sc.SceneParams())
    bare = sw.build_static_world(_bend(), np.zeros((0, 5)), 0, 3, sensor, 1.0, None, BARE)
    assert len(full) > len(bare) + 100
    np.testing.assert_array_equal(full[:len(bare)], bare)


def test_clutter_never_crosses_a_sight_line() -> None:
    sensor = SensorParams()
    targets = np.array([[20.0, 12.0], [45.0, -15.0], [75.0, 30.0]])
    sight = sw.sight_segments(np.zeros((3, 2)), targets)
    world = sw.build_static_world(_bend(), np.zeros((0, 5)), 0, 5, sensor, 1.0, sight, sc.SceneParams())
    footprints = np.column_stack([world[:, 1:3], world[:, 4], world[:, 5], np.where(world[:, 0] == BOX,
                                                                                   world[:, 6], world[:, 5])])
    assert not any(sw._crosses(f, sight, 0.29) for f in footprints)


def test_sight_line_test_is_exact_for_thin_fences() -> None:
    line = np.array([[0.0, 0.0, 40.0, 0.0]])
    fence = np.array([17.3, 0.0, np.pi / 2, 1.5, 0.04])  # a 3 m fence across the line, 4 cm thick
    assert sw._crosses(fence, line, 0.0)
    beside, beyond = fence + np.array([0.0, 1.6, 0.0, 0.0, 0.0]), fence + np.array([30.0, 0.0, 0.0, 0.0, 0.0])
    assert not sw._crosses(beside, line, 0.0)
    assert sw._crosses(beside, line, 0.3)  # ...but within the margin
    assert not sw._crosses(beyond, line, 0.3)  # past the line's end


def test_roadside_clutter_shortens_the_upper_rings_on_a_tuning_frame() -> None:
    """Tuning frame 20 of sequence 0000: the kerb band, shrubs and rear facades stop the upper beams sooner."""
    means = []
    for world in (sc.SceneParams(), BARE):
        params = SimulatorParams(world=world)
        points = simulate_tracking_frame(default_root(), 0, 20, params)
        points = points[in_azimuth_window(points, params.sensor)]
        upper = points[rings_by_elevation(points, params.sensor) <= 15]
        means.append(float(np.hypot(upper[:, 0], upper[:, 1]).mean()))
    assert means[0] < 0.9 * means[1]


def test_foliage_scatters_in_depth_keeps_its_shape_and_lets_some_beams_through() -> None:
    params = _ideal()
    bush = _box(8.0, 0.0, 1.0, 2.0, 1.2, free_path=1.0, obj=0)
    wall = _box(14.0, 0.0, 0.2, 4.0, 3.0, obj=1)
    scene = sc.Scene(np.array([bush, wall]), _ground(params.sensor))
    points, ids = cast(scene, params, 1, with_ids=True)
    r = np.hypot(points[:, 0], points[:, 1])
    on_bush = ids == 0
    assert on_bush.sum() > 200 and (ids == 1).sum() > 20  # some beams pass the 2 m of foliage
    assert r[on_bush].min() > 6.9 and r[on_bush].max() < 9.2  # inside the bush (entry 7 m, exit 9 m)
    assert np.std(r[on_bush]) > 0.2  # scattered through its depth, not a flat face
    # one free path per foliage cell, from a fixed seed: another sweep seed gives the same bush
    again, ids_again = cast(scene, params, 99, with_ids=True)
    np.testing.assert_array_equal(again[ids_again == 0, :3], points[on_bush, :3])
    # neighbouring beams through one cell meet the same leaves: most range steps along a ring are tiny
    steps = np.abs(np.diff(r[on_bush]))
    assert np.median(steps) < 0.05


def test_dropout_loses_returns_without_passing_the_beam() -> None:
    params = _ideal()
    front = _box(10.0, 0.0, 0.3, 2.0, 1.0, dropout=0.5, obj=0)
    back = _box(16.0, 0.0, 0.3, 1.0, 0.8, obj=1)  # in the front box's shadow
    scene = sc.Scene(np.array([front, back]), _ground(params.sensor))
    _, ids = cast(scene, params, 4, with_ids=True)
    solid = sc.Scene(np.array([[*front[:DROPOUT], 0.0], back]), _ground(params.sensor))
    _, ids_solid = cast(solid, params, 4, with_ids=True)
    assert 0.4 < (ids == 0).sum() / (ids_solid == 0).sum() < 0.6
    assert (ids == 1).sum() == 0


def test_nothing_is_returned_beyond_80_m() -> None:
    params = _ideal()
    assert params.sensor.max_range == 80.0
    for x, seen in ((60.0, True), (100.0, False)):
        wall = _box(x, 0.0, 0.5, 30.0, 15.0)
        points = cast(sc.Scene(np.array([wall]), _ground(params.sensor)), params, 0)
        upper = points[points[:, 2] > -1.0]
        assert (len(upper) > 1000) == seen
        assert np.linalg.norm(points[:, :3], axis=1).max() < 80.0 + 1e-3


@pytest.mark.parametrize("category", ["Car", "Van"])
def test_car_bodies_and_cabins_carry_the_dropout(category: str) -> None:
    from framework.kitti.calib import read_calibration
    from framework.kitti.layout import KittiTrackingRoot

    calibration = read_calibration(KittiTrackingRoot(default_root()).calib_path(0))
    boxes = Boxes(np.array([[15.0, 0.0, 0.0, 2.0, 0.9]]), z=np.array([-0.9]), half_height=np.array([0.75]))
    params = sc.SceneParams(car_dropout=0.3)
    rows = sc.label_primitives(np.array([CATEGORY_CODES[category]]), boxes, calibration, np.array([4]), 0, 0, params)
    assert len(rows) == 2 and np.all(rows[:, DROPOUT] == 0.3)
