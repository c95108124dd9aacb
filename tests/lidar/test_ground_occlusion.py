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

from framework.geometry.grid import GridSpec, check_tiles
from framework.kitti.calib import read_calibration
from framework.kitti.lidar import read_velodyne
from framework.lidar.ground import fit_ground, flat_ground, ground_height
from framework.lidar.occlusion import beam_model, lidar_tile_visibility, lidar_visibility, occlusion_image
from framework.lidar.points import (
    MIN_RINGS,
    N_RINGS,
    laser_rings,
    ring_elevations,
    rings_by_elevation,
    velodyne_to_bev,
)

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

    # steep enough that the level initial plane misses part of every supertile (its 6 m span rises 0.58 m),
    # so the exact refit has strictly more inliers; a gentler tilt that keeps all points within 0.15 m of
    # the level plane ties with it, and the level plane is kept (as in the authors' code)
    z = -1.65 + 0.06 * x - 0.04 * y
    planes = fit_ground(np.column_stack([x, y, z]), SPEC)
    normal = np.array([-0.06, 0.04, 1.0]) / math.sqrt(1 + 0.06**2 + 0.04**2)
    np.testing.assert_allclose(planes[..., :3], np.broadcast_to(normal, planes[..., :3].shape), atol=1e-7)
    probe = np.array([[10.0, -5.0], [40.0, 20.0], [0.0, 0.0]])
    # undivided elevation d − a·x − b·y = c·(exact elevation)
    np.testing.assert_allclose(ground_height(planes, SPEC, probe),
                               normal[2] * (-1.65 + 0.06 * probe[:, 0] - 0.04 * probe[:, 1]), atol=1e-7)


def test_ground_ignores_a_car_on_the_road_and_fills_empty_tiles() -> None:
    rng = np.random.default_rng(1)
    road = np.column_stack([rng.uniform(3, 21, 6000), rng.uniform(-6, 6, 6000), rng.normal(-1.65, 0.02, 6000)])
    car = np.column_stack([rng.uniform(8, 12, 1500), rng.uniform(-1, 1, 1500), rng.uniform(-1.3, -0.1, 1500)])
    planes = fit_ground(np.vstack([road, car]), SPEC)
    centres = SPEC.tile_centres()
    heights = ground_height(planes, SPEC, centres.reshape(-1, 2)).reshape(SPEC.shape)
    on_road = (np.abs(centres[..., 0] - 12) < 9) & (np.abs(centres[..., 1]) < 6)
    # the car (0.35 m and more above the road) does not lift the road. The plane holds the road within the
    # 0.15 m inlier band, not on its mean: the level initial plane (a height-bin centre) already has every
    # road point as an inlier, and a refit replaces it only with strictly more (the authors' rule)
    np.testing.assert_allclose(heights[on_road], -1.65, atol=0.15)
    assert (planes[..., 2] == 1.0).all()
    # tiles far from the points copy fitted planes: a handful of distinct planes, all near the road level
    assert len({tuple(p) for p in planes.reshape(-1, 4)}) <= 20
    np.testing.assert_allclose(heights, -1.65, atol=0.15)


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


def _ring_pattern(n_rings: int = 60) -> np.ndarray:
    """y of ``n_rings`` rings of 10 points (5 with y > 0, then 5 with y < 0): ring k starts at index 10·k."""
    return np.tile(np.r_[np.ones(5), -np.ones(5)], n_rings)


def _rings_of(ys: np.ndarray) -> np.ndarray:
    return laser_rings(np.column_stack([np.ones_like(ys), ys, np.zeros_like(ys)]))


def test_split_jitter_keeps_the_later_start() -> None:
    # a second neg→pos change 2 points after ring 6's start (index 60): the earlier start is dropped
    ys = _ring_pattern()
    ys[61] = -1.0
    expected = np.repeat(np.arange(60), 10)
    expected[60:62] = 5  # ring 6 starts at 62, the later of the two
    np.testing.assert_array_equal(_rings_of(ys), expected)


def test_a_sign_rise_through_zero_counts_once_at_its_end() -> None:
    # ring 18's start: … −1, 0, +1 … with the 0 at index 179: rises at 179 (−→0) and 180 (0→+), 1 apart,
    # so the ring starts at 180 as without the zero; a lone 0→+ rise (index 300) is a start too
    ys = _ring_pattern()
    ys[179] = 0.0
    ys[295:300] = 0.0  # ring 29's tail is 0 instead of negative: 0→+ at 300
    np.testing.assert_array_equal(_rings_of(ys), np.repeat(np.arange(60), 10))


def test_starts_next_to_the_ends_of_the_sweep() -> None:
    # first point negative: a rise at index 1, 1 point after the implicit start 0 → one start, ring 0 = [0, 10)
    # last point positive after a negative tail: a rise at 599, 1 point before the end → dropped
    ys = _ring_pattern()
    ys[0] = -1.0
    ys[599] = 1.0
    np.testing.assert_array_equal(_rings_of(ys), np.repeat(np.arange(60), 10))


# --------------------------------------------------------------------------- occlusion details (authors' code)

#: Check tile (5, 17): near corner (12, 3) at distance 12.37; far edge x = 15, bearings atan2(3, 15) = 0.1974
#: → bin 119 and atan2(6, 15) = 0.3805 → bin 138. Ring 10 (−0.33°, slope −0.0258, intercept 0.2054) passes
#: 1.54 m above the level ground there: c = −1.65 − 0.2054 + 0.0258·12.37 = −1.54 ∈ [−2, −0.2), in the window.
TILE = (5, 17)


def _single_tile_image_points(far_bin: int | None, ring: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """Points: an occluder at 5 m in every pixel of rings 0..54, bins 100..160, but 50 m at (ring, far_bin)."""
    rr, bb = np.meshgrid(np.arange(55), np.arange(100, 161), indexing="ij")
    rr, bb = rr.ravel(), bb.ravel()
    rng = np.where((rr == ring) & (bb == far_bin), 50.0, 5.0)
    az = -1.0 + 0.01 * (bb + 0.5)
    return np.column_stack([rng * np.cos(az), rng * np.sin(az), np.zeros_like(az)]), rr.astype(np.int64)


def _one_tile_visibility(far_bin: int | None, planes: np.ndarray | None = None) -> float:
    mask = np.zeros(SPEC.shape, dtype=bool)
    mask[TILE] = True
    points, rings = _single_tile_image_points(far_bin)
    vis = lidar_tile_visibility(points, rings, flat_ground(SPEC) if planes is None else planes, SPEC, check=mask)
    return float(vis[TILE])


def test_the_slice_includes_the_bins_of_both_far_edge_bearings() -> None:
    # all relevant pixels occluded (5 m < 12.37 − 3) except one see-through pixel: visibility 0.05 + 0.95/40
    # when that pixel is in the slice [119, 138] (both ends included), the floor 0.05 when it is just outside
    one_pixel = 0.05 + 0.95 / 40
    assert _one_tile_visibility(None) == pytest.approx(0.05, abs=1e-12)
    for b, expected in ((118, 0.05), (119, one_pixel), (138, one_pixel), (139, 0.05)):
        assert _one_tile_visibility(b) == pytest.approx(expected, abs=1e-12), b


def test_ground_height_is_not_divided_by_the_normal_z() -> None:
    planes = np.zeros((*SPEC.shape, 4))
    planes[...] = (0.6, 0.0, 0.8, 1.0)
    assert ground_height(planes, SPEC, [[1.0, 0.0]])[0] == pytest.approx(0.4, abs=1e-12)  # not 0.4 / 0.8
    # in the occlusion model too: (0, 0, 0.5, −1.65) puts the corner at −1.65 like the level plane (divided: −3.3,
    # where ring 10 would be 3.2 m above the ground and out of the window)
    halved = np.zeros((*SPEC.shape, 4))
    halved[...] = (0.0, 0.0, 0.5, -1.65)
    assert _one_tile_visibility(119, halved) == pytest.approx(0.05 + 0.95 / 40, abs=1e-12)


# --------------------------------------------------------------------------- ground details (authors' code)


def _ring_layer(count: int, z: float, centre: tuple[float, float], radius: float = 1.0) -> np.ndarray:
    """``count`` points at height z on a circle around ``centre``: a level layer whose mean is the centre."""
    t = 2 * np.pi * np.arange(count) / count
    return np.column_stack([centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t), np.full(count, z)])


#: Centre of tile (0, 0) (x ∈ [−3, 0), y ∈ [−48, −45)): covered by layer-0 supertile (0, 0) only.
CORNER = (-1.5, -46.5)


def _single_supertile_plane(*layers: tuple[int, float]) -> np.ndarray:
    """fit_ground of level layers (count, z) in tile (0, 0) alone: every tile copies that supertile's plane."""
    pts = np.vstack([_ring_layer(n, z, CORNER) if n > 1 else np.array([[*CORNER, z]]) for n, z in layers])
    planes = fit_ground(pts, SPEC)
    np.testing.assert_array_equal(planes, np.broadcast_to(planes[0, 0], planes.shape))
    return planes[0, 0]


def test_ties_in_inliers_keep_the_earlier_plane() -> None:
    # z range 0.1 < 0.3: one bin, initial plane at min(max z, min z + 0.15) = −1.9 with 301 inliers; the PCA
    # refit through their mean, −1.9 − 0.1/301, has the same 301: the initial plane is kept, not the refit
    plane = _single_supertile_plane((1, -2.0), (300, -1.9))
    np.testing.assert_allclose(plane, (0.0, 0.0, 1.0, -1.9), atol=1e-12)


def test_initial_height_from_equal_bins_over_the_height_range() -> None:
    # z from −2 to −1.35: range 0.65 → ⌊0.65/0.3⌋ + 1 = 3 bins of 0.2167 m, holding 1, 200 (z = −1.72) and
    # 301 (z = −1.55, −1.35) points. The lowest bin above half the fullest is bin 1: start at −2 + 1.5·0.2167
    # = −1.675, with 500 inliers (both layers). The refit, through their mean −1.618, has the same 500, so
    # the initial plane stays. (Fixed 0.3 m bins from min z would start at −1.85 and end on −1.72.)
    plane = _single_supertile_plane((1, -2.0), (200, -1.72), (300, -1.55), (1, -1.35))
    np.testing.assert_allclose(plane, (0.0, 0.0, 1.0, -2.0 + 1.5 * 0.65 / 3), atol=1e-12)


def test_a_supertile_tie_goes_to_the_one_holding_the_tile_in_its_lower_y_column() -> None:
    # 200 level points in tile (0, 0) (layer-0 supertile (0, 0), z = −1.6) and 200 in tile (2, 2) (layer-1
    # supertile (0, 0) and layer-0 supertile (1, 1), z = −1.7): equal scores 200. Tile (1, 1) is covered by
    # layer-0 (0, 0), where it is in the upper-y column, and layer-1 (0, 0), where it is in the lower one.
    pts = np.vstack([_ring_layer(200, -1.6, (-1.5, -46.5)), _ring_layer(200, -1.7, (4.5, -40.5))])
    planes = fit_ground(pts, SPEC)
    assert planes[1, 1, 3] == pytest.approx(-1.7, abs=1e-12)
    assert planes[0, 0, 3] == pytest.approx(-1.6, abs=1e-12)


def test_empty_tiles_prefer_the_lower_j_neighbour_on_equal_distance() -> None:
    # P: points only in tile (3, 0) → plane of layer-0 supertile (1, 0), tiles (2..3, 0..1), z = −1.55.
    # Q: points only in tile (0, 3) → layer-0 supertile (0, 1), tiles (0..1, 2..3), z = −1.75.
    # Tile (2, 2) is one step from P's (2, 1) and from Q's (1, 2): the forward pass looks at (i, j−1) first
    # and keeps it on the tie, so (2, 2) copies P.
    pts = np.vstack([_ring_layer(200, -1.55, (7.5, -46.5)), _ring_layer(200, -1.75, (-1.5, -37.5))])
    planes = fit_ground(pts, SPEC)
    assert planes[2, 1, 3] == pytest.approx(-1.55, abs=1e-12) and planes[1, 2, 3] == pytest.approx(-1.75, abs=1e-12)
    assert planes[2, 2, 3] == pytest.approx(-1.55, abs=1e-12)


def _level_refits(z: np.ndarray, n_planes: int) -> list[tuple[float, int]]:
    """Reference for level layers: (height, inliers) of each plane scored, from the equal-bin initial height.

    With every layer level and centred on the same point, each PCA refit is level through the inlier
    mean, so the search is the 1-D recurrence h ← mean{z : |z − h| < 0.15}.
    """
    span = z.max() - z.min()
    k = int(span / 0.3) + 1
    counts, _ = np.histogram(z, bins=k)
    h = (np.flatnonzero(counts > counts.max() / 2)[0] + 0.5) * span / k + z.min()
    out = []
    for _ in range(n_planes):
        inliers = np.abs(z - h) < 0.15
        out.append((float(h), int(inliers.sum())))
        h = z[inliers].mean()
    return out


def test_at_most_eight_planes_are_scored() -> None:
    # a slowly climbing staircase of level layers 4 cm apart (counts found by search): each refit lands
    # 1.5–3 cm higher and every second plane gains inliers. Of the 8 planes scored the 7th has the most
    # (307); a 9th would have 363. 922 points spread 0.8–2 m higher are never inliers and keep the
    # fraction below the plane at 5 % (< 10 %), so the fit is accepted.
    counts = [26, 25, 26, 23, 25, 37, 31, 42, 45, 43, 61, 79, 67]
    stairs = np.vstack([_ring_layer(n, -2.0 + 0.04 * k, CORNER) for k, n in enumerate(counts)])
    canopy = np.column_stack([np.full(922, CORNER[0]), np.full(922, CORNER[1]), np.linspace(-0.8, 0.405, 922)])
    pts = np.vstack([stairs, canopy])
    scored = _level_refits(pts[:, 2], 9)
    h8, n8 = max(scored[:8], key=lambda s: s[1])
    h9, n9 = max(scored, key=lambda s: s[1])
    assert (n8, n9) == (307, 363) and h9 - h8 > 0.04
    planes = fit_ground(pts, SPEC)
    np.testing.assert_allclose(planes[0, 0], (0.0, 0.0, 1.0, h8), atol=1e-9)
