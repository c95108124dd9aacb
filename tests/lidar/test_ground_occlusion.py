"""Ground planes, laser rings and lidar tile visibility (SPEC §1.6) on real KITTI sweeps and synthetic scenes.

Real data: the six KITTI object frames in ``data/kitti_object/training`` (velodyne, calib, label_2).
Synthetic sweeps are ray-cast with the same beam model the occlusion code assumes, so the expected
visibilities follow from geometry alone.
"""

from __future__ import annotations

import math
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from framework.kitti.calib import read_calibration
from framework.kitti.lidar import read_velodyne
from framework.lidar.ground import fit_ground, flat_ground, ground_height
from framework.lidar.occlusion import beam_model, lidar_tile_visibility, occlusion_image
from framework.lidar.points import (
    MIN_RINGS,
    N_RINGS,
    laser_rings,
    ring_elevations,
    rings_by_elevation,
    velodyne_to_bev,
)
from plugins.trackers.pdfmht.grid import GridSpec, check_tiles
from plugins.trackers.pdfmht.visibility import lidar_visibility

ROOT = Path(__file__).resolve().parents[2] / "data" / "kitti_object" / "training"
FRAMES = range(6)
SPEC = GridSpec()
CHECK = check_tiles(SPEC)

needs_data = pytest.mark.skipif(not (ROOT / "velodyne" / "000000.bin").exists(), reason="KITTI object frames absent")


@cache
def _frame(index: int) -> tuple[np.ndarray, object]:
    raw = read_velodyne(ROOT / "velodyne" / f"{index:06d}.bin")
    calib = read_calibration(ROOT / "calib" / f"{index:06d}.txt")
    return raw, calib


@cache
def _processed(index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(bev points, rings, visibility, planes) of one frame."""
    raw, calib = _frame(index)
    vis, planes = lidar_visibility(SPEC, raw, calib)
    return velodyne_to_bev(raw, calib), laser_rings(raw), vis, planes


def _cars(index: int) -> list[tuple[float, float, float, float, float]]:
    """Labelled cars as (x, y, bottom z, half length, half width) in the BEV frame."""
    out = []
    for line in (ROOT / "label_2" / f"{index:06d}.txt").read_text().splitlines():
        cells = line.split()
        if cells and cells[0] == "Car":
            _, w, length = (float(c) for c in cells[8:11])
            x_cam, y_cam, z_cam = (float(c) for c in cells[11:14])
            out.append((z_cam, -x_cam, -y_cam, length / 2, w / 2))  # KITTI location = bottom centre
    return out


# --------------------------------------------------------------------------- real frames


@needs_data
@pytest.mark.parametrize("index", FRAMES)
def test_ring_recovery_finds_the_lasers(index: int) -> None:
    raw, _ = _frame(index)
    rings = laser_rings(raw)
    assert rings.max() + 1 >= MIN_RINGS
    assert (np.diff(rings) >= 0).all()  # rings follow the file order
    # ring 0 is the highest laser: the median elevation falls ring after ring
    elev = np.arctan2(raw[:, 2], np.hypot(raw[:, 0], raw[:, 1]))
    medians = np.array([np.median(elev[rings == r]) for r in range(rings.max() + 1)])
    assert (np.diff(medians) < 0).mean() > 0.9
    # and sits within a degree of the nominal table (SPEC §1.6)
    assert np.abs(medians - ring_elevations()[: len(medians)]).max() < math.radians(1.0)


@needs_data
@pytest.mark.parametrize("index", FRAMES)
def test_ground_near_the_car_is_camera_height_below(index: int) -> None:
    _, _, _, planes = _processed(index)
    xy = np.array([[x, y] for x in (3.0, 5.0, 7.0) for y in (-2.0, 0.0, 2.0)])
    assert np.abs(ground_height(planes, SPEC, xy) + 1.65).max() < 0.2
    normals = planes[..., :3]
    np.testing.assert_allclose(np.linalg.norm(normals, axis=-1), 1.0, atol=1e-9)
    assert (planes[..., 2] > 0.99).all()


@needs_data
@pytest.mark.parametrize("index", FRAMES)
def test_labelled_cars_stand_on_the_fitted_ground(index: int) -> None:
    _, _, _, planes = _processed(index)
    cars = [c for c in _cars(index) if SPEC.inside(SPEC.tile_of([c[:2]]))[0]]
    for x, y, bottom, _, _ in cars:
        assert abs(ground_height(planes, SPEC, [[x, y]])[0] - bottom) < 0.3, (index, x, y)


@needs_data
def test_some_labelled_cars_are_on_the_grid() -> None:
    on_grid = [c for i in FRAMES for c in _cars(i) if SPEC.inside(SPEC.tile_of([c[:2]]))[0]]
    assert len(on_grid) >= 4


@needs_data
@pytest.mark.parametrize("index", FRAMES)
def test_road_straight_ahead_is_visible(index: int) -> None:
    _, _, vis, _ = _processed(index)
    assert (vis[2:9, 15:17] > 0.5).all()  # x ∈ [3, 24), y ∈ [−3, 3)
    assert (vis[~CHECK] == 0).all()
    assert (vis[CHECK] >= 0.05).all() and (vis <= 1).all()


@needs_data
def test_tiles_behind_a_labelled_car_are_less_visible() -> None:
    """Frame 2: the car 34 m ahead shadows the tile behind it, the open lane beside stays visible.

    Under the SPEC model a car closer than ~20 m hardly lowers visibility (frame 3): beams up to
    2 m above the road pass over a 1.6 m car and ≥ 40 see-through pixels saturate the tile. The
    occlusion image itself must still show that close car (next test).
    """
    _, _, vis, _ = _processed(2)
    (x, y, _, _, _), = [c for c in _cars(2) if c[0] < 40]
    scale = (x + 6.0) / x
    i, j = SPEC.tile_of([[x * scale, y * scale]])[0]
    assert vis[i, j] < 0.75
    assert vis[i, j] < vis[i, j + 1] - 0.2  # the lane towards the centre line is open


@needs_data
def test_occlusion_image_shows_a_close_car() -> None:
    points, rings, _, _ = _processed(3)
    image = occlusion_image(points, rings)
    (x, y, bottom, half_l, _), = _cars(3)
    slopes, intercepts = beam_model()
    near = x - half_l
    hits_car = (intercepts + slopes * near - bottom > 0.3) & (intercepts + slopes * near - bottom < 1.2)
    centre_bin = int(math.floor((math.atan2(y, x) + 1.0) / 0.01))
    pixels = image[hits_car, centre_bin - 4 : centre_bin + 5]
    seen = pixels[pixels > 0]
    assert len(seen) > 0.5 * pixels.size
    assert np.median(seen) == pytest.approx(near, abs=1.0)


@needs_data
def test_elevation_fallback_when_the_order_is_lost() -> None:
    raw, _ = _frame(0)
    shuffled = raw[np.random.default_rng(0).permutation(len(raw))]
    by_order = laser_rings(raw)
    fallback = laser_rings(shuffled)
    np.testing.assert_array_equal(np.sort(fallback), np.sort(rings_by_elevation(raw)))
    # approximate only (nominal elevations): most points land within a ring of the true one
    assert (np.abs(rings_by_elevation(raw) - by_order) <= 1).mean() > 0.6


# --------------------------------------------------------------------------- synthetic


def _raycast(wall: tuple[float, float, float, float] | None = None, step: float = 0.002) -> tuple[np.ndarray, ...]:
    """Rings 0..63 over azimuth [−1, 1) on flat ground z = −1.65, optional wall x = x_w, |y − y_c| ≤ w/2.

    The wall (x_w, y_c, width, top z) is vertical; beams follow the occlusion beam model.
    """
    slopes = np.tan(ring_elevations()) - 0.02
    intercepts = np.r_[beam_model()[1], 0.126 - 0.00032 * (np.arange(55, 64) - 32.0)]
    pts, rr = [], []
    for r in range(N_RINGS):
        for az in np.arange(-1.0, 1.0, step):
            hit = math.inf
            if slopes[r] < 0:
                hit = (-1.65 - intercepts[r]) / slopes[r]
            if wall is not None:
                x_w, y_c, width, top = wall
                d = x_w / math.cos(az)
                z = intercepts[r] + slopes[r] * d
                if abs(x_w * math.tan(az) - y_c) <= width / 2 and -1.65 <= z <= top and d < hit:
                    hit = d
            if hit < 120.0:
                pts.append((hit * math.cos(az), hit * math.sin(az), intercepts[r] + slopes[r] * hit))
                rr.append(r)
    return np.array(pts).reshape(-1, 3), np.array(rr, dtype=np.int64)


def test_flat_and_tilted_point_planes_are_recovered() -> None:
    g = np.arange(-3.0, 57.0, 0.25) + 0.125
    h = np.arange(-48.0, 48.0, 0.25) + 0.125
    x, y = (a.ravel() for a in np.meshgrid(g, h, indexing="ij"))
    flat = fit_ground(np.column_stack([x, y, np.full_like(x, -1.65)]), SPEC)
    np.testing.assert_allclose(flat, flat_ground(SPEC), atol=1e-9)

    z = -1.65 + 0.03 * x - 0.02 * y
    planes = fit_ground(np.column_stack([x, y, z]), SPEC)
    normal = np.array([-0.03, 0.02, 1.0]) / math.sqrt(1 + 0.03**2 + 0.02**2)
    np.testing.assert_allclose(planes[..., :3], np.broadcast_to(normal, planes[..., :3].shape), atol=1e-7)
    probe = np.array([[10.0, -5.0], [40.0, 20.0], [0.0, 0.0]])
    np.testing.assert_allclose(ground_height(planes, SPEC, probe), -1.65 + 0.03 * probe[:, 0] - 0.02 * probe[:, 1],
                               atol=1e-7)


def test_ground_ignores_a_car_on_the_road_and_fills_empty_tiles() -> None:
    rng = np.random.default_rng(1)
    road = np.column_stack([rng.uniform(3, 21, 6000), rng.uniform(-6, 6, 6000), rng.normal(-1.65, 0.02, 6000)])
    car = np.column_stack([rng.uniform(8, 12, 1500), rng.uniform(-1, 1, 1500), rng.uniform(-1.3, -0.1, 1500)])
    planes = fit_ground(np.vstack([road, car]), SPEC)
    centres = SPEC.tile_centres()
    heights = ground_height(planes, SPEC, centres.reshape(-1, 2)).reshape(SPEC.shape)
    on_road = (np.abs(centres[..., 0] - 12) < 9) & (np.abs(centres[..., 1]) < 6)
    np.testing.assert_allclose(heights[on_road], -1.65, atol=0.02)  # the car does not lift the road
    # tiles far from the points copy fitted planes: a handful of distinct planes, all near the road level
    assert len({tuple(p) for p in planes.reshape(-1, 4)}) <= 20
    np.testing.assert_allclose(heights, -1.65, atol=0.1)


def test_empty_sweep_is_unclear_everywhere() -> None:
    vis = lidar_tile_visibility(np.zeros((0, 3)), np.zeros(0, dtype=np.int64), flat_ground(SPEC), SPEC)
    np.testing.assert_array_equal(vis, np.where(CHECK, 0.3, 0.0))
    np.testing.assert_array_equal(fit_ground(np.zeros((0, 3)), SPEC), flat_ground(SPEC))


@needs_data
def test_empty_velodyne_file_through_the_chain() -> None:
    _, calib = _frame(0)
    vis, planes = lidar_visibility(SPEC, np.zeros((0, 4), np.float32), calib)
    np.testing.assert_array_equal(vis, np.where(CHECK, 0.3, 0.0))
    np.testing.assert_array_equal(planes, flat_ground(SPEC))


def test_a_wall_hides_the_tiles_behind_it() -> None:
    points, rings = _raycast(wall=(12.0, 0.0, 8.0, 1.35))
    planes = fit_ground(points, SPEC)
    np.testing.assert_allclose(ground_height(planes, SPEC, [[30.0, 10.0]]), -1.65, atol=0.02)
    vis = lidar_tile_visibility(points, rings, planes, SPEC)
    # tiles x ∈ [18, 36), y ∈ [−3, 3): far-edge span inside the wall's ±0.32 rad, corner > 3 m behind it
    np.testing.assert_allclose(vis[7:13, 15:17], 0.05)
    # in front of the wall, and beside it at the same range, the road is open
    assert (vis[2:5, 15:17] == 1.0).all()
    assert (vis[7:13, 21] == 1.0).all()  # y ∈ [15, 18): bearings beyond the wall's edge
    open_road = lidar_tile_visibility(*_raycast(), planes, SPEC)
    # without the wall every check tile is at least as visible, and fully visible up to 33 m; farther
    # tiles span fewer than 40 pixels (narrow bins × few rings), so the SPEC formula caps them below 1
    assert (open_road[CHECK] >= vis[CHECK]).all()
    assert (open_road[:12][CHECK[:12]] == 1.0).all()
    assert (open_road[CHECK] > 0.3).all()


def test_rings_by_elevation_inverts_the_nominal_table() -> None:
    elev = ring_elevations()
    ring = np.repeat(np.arange(N_RINGS), 50)
    az = np.random.default_rng(2).uniform(-np.pi, np.pi, len(ring))
    rng = np.random.default_rng(3).uniform(5, 60, len(ring))
    pts = np.column_stack([rng * np.cos(az), rng * np.sin(az), rng * np.tan(elev[ring])])
    np.testing.assert_array_equal(rings_by_elevation(pts), ring)


def test_split_jitter_is_dropped() -> None:
    # 60 rings of 10 points (y positive, then negative): ring k starts at index 10·k
    ys = np.tile(np.r_[np.ones(5), -np.ones(5)], 60)
    ys[61] = -1.0  # jitter: a second neg→pos change at index 62, 2 points after ring 6's start
    pts = np.column_stack([np.ones_like(ys), ys, np.zeros_like(ys)])
    rings = laser_rings(pts)
    assert rings.max() == 59
    np.testing.assert_array_equal(rings, np.repeat(np.arange(60), 10))
