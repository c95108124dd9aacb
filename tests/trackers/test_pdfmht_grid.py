"""PDFMHT occupancy grid, 5 × 5 object subgrids and tile visibility (SPEC §1.6; the tile grid: tests/geometry)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.ndimage import correlate, map_coordinates

from framework.errors import ConfigError
from framework.geometry.grid import GridSpec, check_tiles
from plugins.trackers.pdfmht.occupancy import OccupancyGrid, OccupancyParams
from plugins.trackers.pdfmht.subgrid import gaussian_to_subgrid, object_visibility
from plugins.trackers.pdfmht.visibility import constant_visibility, track_visibility

SPEC = GridSpec()


def ego(dx: float = 0.0, dy: float = 0.0, yaw: float = 0.0) -> np.ndarray:
    """4 × 4 BEV transform previous → current: p' = R(yaw)·p + (dx, dy)."""
    out = np.eye(4)
    c, s = np.cos(yaw), np.sin(yaw)
    out[:2, :2] = [[c, -s], [s, c]]
    out[0, 3], out[1, 3] = dx, dy
    return out


# --- occupancy -------------------------------------------------------------------------------------


@pytest.mark.parametrize(("visibility", "expected"), [(1.0, 0.05), (0.3, 0.15), (0.05, 0.51), (0.0, 1.0)])
def test_occupancy_fixed_points(visibility: float, expected: float) -> None:
    grid = OccupancyGrid(SPEC)
    vis = np.full(SPEC.shape, visibility)
    for _ in range(300):
        grid.predict()
        after_predict = grid.values[10, 16]
        grid.observe(vis)
    assert after_predict == pytest.approx(expected, abs=0.02)
    # the closed form 0.05 / (1 − 0.95 (1 − v)) away from the edges
    assert after_predict == pytest.approx(0.05 / (1 - 0.95 * (1 - visibility)), abs=1e-4)


def test_predict_matches_scipy_correlate() -> None:
    rng = np.random.default_rng(3)
    grid = OccupancyGrid(SPEC)
    start = rng.uniform(0, 2, SPEC.shape)
    grid.observe(1.0 - start)  # values ← 1·start
    grid.predict()
    kernel = np.array(OccupancyParams().kernel)
    expected = correlate(start, kernel, mode="constant", cval=1.0) + 0.05
    expected[0, 15:17] = 0.0
    np.testing.assert_allclose(grid.values, expected, rtol=1e-12, atol=1e-12)


def test_never_observed_stays_one_and_host_zeroed() -> None:
    grid = OccupancyGrid(SPEC)
    for _ in range(5):
        grid.predict()
    assert grid.values[0, 15] == 0.0 and grid.values[0, 16] == 0.0
    np.testing.assert_allclose(grid.values[5:, :], 1.0)


def test_warp_only_after_buffer_distance() -> None:
    grid = OccupancyGrid(SPEC)
    grid.observe(np.random.default_rng(0).uniform(0, 1, SPEC.shape))
    before = grid.values.copy()
    assert not grid.reorient(ego(dx=-0.5))
    assert not grid.reorient(ego(dx=-0.6))
    np.testing.assert_array_equal(grid.values, before)
    np.testing.assert_allclose(grid.pending_motion[0, 2], -1.1)
    assert grid.reorient(ego(dx=-0.5))  # accumulated 1.6 m > 1.2 m
    np.testing.assert_allclose(grid.pending_motion, np.eye(3))
    assert not np.array_equal(grid.values, before)
    assert not grid.reorient(ego(dy=-5.0))  # only x translation triggers the warp (authors')


def test_warp_three_metres_forward_shifts_one_tile() -> None:
    grid = OccupancyGrid(SPEC)
    grid.observe(np.random.default_rng(1).uniform(0, 1, SPEC.shape))
    before = grid.values.copy()
    assert grid.reorient(ego(dx=-3.0))  # the car drove 3 m forward: the world moved 3 m back
    np.testing.assert_allclose(grid.values[:-1], before[1:], atol=1e-9)
    np.testing.assert_allclose(grid.values[-1], 1.0, atol=1e-9)  # entered from outside: border value


def test_warp_lateral_and_uniform_under_rotation() -> None:
    grid = OccupancyGrid(SPEC)
    grid.observe(np.random.default_rng(2).uniform(0, 1, SPEC.shape))
    before = grid.values.copy()
    assert grid.reorient(ego(dx=-6.0, dy=3.0))  # two tiles back, one tile left
    np.testing.assert_allclose(grid.values[:-2, 1:], before[2:, :-1], atol=1e-9)
    uniform = OccupancyGrid(SPEC)
    uniform.observe(np.full(SPEC.shape, 0.7))
    assert uniform.reorient(ego(dx=-2.0, yaw=np.radians(5)))
    np.testing.assert_allclose(uniform.values[3:15, 8:24], 0.3, atol=1e-12)  # pre-images inside the grid


def test_warp_with_rotation_matches_map_coordinates() -> None:
    grid = OccupancyGrid(SPEC)
    grid.observe(np.random.default_rng(4).uniform(0, 1, SPEC.shape))
    before = grid.values.copy()
    motion = ego(dx=-2.0, dy=0.7, yaw=np.radians(4))
    assert grid.reorient(motion)
    # pre-image (previous frame) of every new tile centre, in fractional old indices
    centres = SPEC.tile_centres().reshape(-1, 2)
    old = (np.linalg.inv(motion)[:2, :2] @ centres.T).T + np.linalg.inv(motion)[:2, 3]
    index = (old - [SPEC.x0, SPEC.y0]) / SPEC.tile - 0.5
    # "grid-constant": samples between the edge cell and the outside blend with cval, like the warp
    expected = map_coordinates(before, index.T, order=1, mode="grid-constant", cval=1.0).reshape(SPEC.shape)
    np.testing.assert_allclose(grid.values, expected, atol=1e-12)
    assert np.isclose(grid.values, 1.0).sum() > 0  # some tiles came from outside the old grid


def test_warp_moves_a_spike_where_the_ego_motion_maps_it() -> None:
    grid = OccupancyGrid(SPEC)
    grid.observe(np.ones(SPEC.shape))  # all 0
    i, j = SPEC.tile_of([[30.0, 10.0]])[0]
    spike = np.zeros((1, 5, 5))
    spike[0, 2, 2] = 1.0
    grid.add_mass([[i, j]], spike, [5.0])  # 5 at the tile of (30, 10); the border brings in 1
    motion = ego(dx=-6.0, dy=-1.0, yaw=np.radians(10))
    assert grid.reorient(motion)
    centre = SPEC.tile_centres()[i, j]
    moved = motion[:2, :2] @ centre + motion[:2, 3]
    peak = np.unravel_index(np.argmax(grid.values), SPEC.shape)
    np.testing.assert_array_equal(peak, SPEC.tile_of([moved])[0])


def test_occupancy_at_and_outside() -> None:
    grid = OccupancyGrid(SPEC)
    grid.observe(np.full(SPEC.shape, 0.75))
    got = grid.occupancy_at([[10.0, 0.0], [100.0, 0.0], [10.0, -60.0]])
    np.testing.assert_allclose(got, [0.25, 1.0, 1.0])


def test_add_mass_clipped_at_edges() -> None:
    grid = OccupancyGrid(SPEC)
    grid.observe(np.ones(SPEC.shape))  # all zero
    probs = np.full((2, 5, 5), 1 / 25)
    grid.add_mass([[0, 0], [10, 10]], probs, [0.5, 1.0])
    assert grid.values.sum() == pytest.approx(1.0 + 0.5 * 9 / 25)
    assert grid.values[0, 0] == pytest.approx(0.5 / 25)
    assert grid.values[10, 10] == pytest.approx(1 / 25)
    with pytest.raises(ValueError):
        grid.add_mass([[0, 0]], probs, [1.0])


def test_reset_values_read_only_and_determinism() -> None:
    def run() -> np.ndarray:
        grid = OccupancyGrid(SPEC)
        rng = np.random.default_rng(7)
        for _ in range(20):
            grid.reorient(ego(dx=-rng.uniform(0, 1.5), dy=rng.normal(0, 0.1), yaw=rng.normal(0, 0.02)))
            grid.predict()
            grid.observe(rng.uniform(0, 1, SPEC.shape))
        return grid.values.copy()

    np.testing.assert_array_equal(run(), run())
    grid = OccupancyGrid(SPEC)
    grid.predict()
    grid.observe(np.full(SPEC.shape, 0.5))
    grid.reorient(ego(dx=-0.5))
    grid.reset()
    np.testing.assert_array_equal(grid.values, 1.0)
    np.testing.assert_array_equal(grid.pending_motion, np.eye(3))
    with pytest.raises(ValueError, match="read-only"):
        grid.values[0, 0] = 3.0
    with pytest.raises(ValueError):
        grid.observe(np.zeros((3, 3)))
    with pytest.raises(ConfigError):
        OccupancyParams(kernel=((1.0, 0.0),))


# --- 5 × 5 subgrid ---------------------------------------------------------------------------------


def brute_force_subgrid(mean: np.ndarray, cov: np.ndarray, centre: np.ndarray, n: int = 300) -> np.ndarray:
    """Exact tile masses of the Gaussian inside the 5 × 5 window, by midpoint integration."""
    lo = np.array([SPEC.x0, SPEC.y0]) + SPEC.tile * (centre - 2)
    step = 5 * SPEC.tile / n
    axis = (np.arange(n) + 0.5) * step
    gx, gy = np.meshgrid(lo[0] + axis, lo[1] + axis, indexing="ij")
    d = np.stack([gx - mean[0], gy - mean[1]], axis=-1)
    density = np.exp(-0.5 * np.einsum("...i,ij,...j", d, np.linalg.inv(cov), d))
    tiles = density.reshape(5, n // 5, 5, n // 5).sum(axis=(1, 3))
    return tiles / tiles.sum()


def test_tiny_covariance_centre_tile() -> None:
    centre, probs = gaussian_to_subgrid([[10.5, 1.5]], [np.diag([1e-4, 1e-4])], SPEC)
    np.testing.assert_array_equal(centre, [[4, 16]])
    assert probs[0, 2, 2] == pytest.approx(1.0, abs=1e-9)
    # a singular covariance is a point mass too, not NaN
    _, probs = gaussian_to_subgrid([[10.5, 1.5]], [np.zeros((2, 2))], SPEC)
    assert probs[0, 2, 2] == pytest.approx(1.0)


@pytest.mark.parametrize("cov", [np.diag([9.0, 9.0]), np.diag([4.0, 9.0]), np.diag([9.0, 4.0])])
def test_axis_aligned_covariance_is_symmetric(cov: np.ndarray) -> None:
    _, probs = gaussian_to_subgrid([[10.5, 1.5]], [cov], SPEC)
    p = probs[0]
    assert np.isfinite(p).all()
    np.testing.assert_allclose(p, p[::-1, :], atol=1e-12)
    np.testing.assert_allclose(p, p[:, ::-1], atol=1e-12)
    if cov[0, 0] == cov[1, 1]:
        np.testing.assert_allclose(p, p.T, atol=1e-12)
    np.testing.assert_allclose(p, brute_force_subgrid(np.array([10.5, 1.5]), cov, np.array([4, 16])), atol=2e-3)


def test_rotated_covariance() -> None:
    mean = np.array([20.3, -4.1])
    angle = np.radians(35)
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    cov = rot @ np.diag([16.0, 1.0]) @ rot.T
    centre, probs = gaussian_to_subgrid([mean], [cov], SPEC)
    exact = brute_force_subgrid(mean, cov, centre[0])
    assert np.abs(probs[0] - exact).max() < 0.05  # bilinear back-rotation smears a little
    assert probs[0].sum() == pytest.approx(1.0, abs=0.1)
    # the elongated axis points to +x +y: the (+, +) corner outweighs the (+, −) corner
    assert probs[0, 4, 4] + probs[0, 3, 3] > 5 * (probs[0, 4, 0] + probs[0, 3, 1])
    # swapping x and y for a mean at a tile centre transposes the table
    mirrored = np.array([[cov[1, 1], cov[0, 1]], [cov[1, 0], cov[0, 0]]])
    _, a = gaussian_to_subgrid([[10.5, 1.5]], [cov], SPEC)
    _, b = gaussian_to_subgrid([[10.5, 1.5]], [mirrored], SPEC)
    np.testing.assert_allclose(a[0], b[0].T, atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(
    mx=st.floats(-10, 70), my=st.floats(-60, 60), sx=st.floats(0.0, 20), sy=st.floats(0.0, 20),
    rho=st.floats(-0.999, 0.999),
)
def test_subgrid_bounds(mx: float, my: float, sx: float, sy: float, rho: float) -> None:
    cov = np.array([[sx * sx, rho * sx * sy], [rho * sx * sy, sy * sy]])
    centre, probs = gaussian_to_subgrid([[mx, my]], [cov], SPEC)
    np.testing.assert_array_equal(centre, SPEC.tile_of([[mx, my]]))
    assert np.isfinite(probs).all()
    assert probs.min() >= 0.0
    assert probs.sum() <= 1.0 + 1e-9


def test_empty_input() -> None:
    centre, probs = gaussian_to_subgrid(np.zeros((0, 2)), np.zeros((0, 2, 2)), SPEC)
    assert centre.shape == (0, 2) and probs.shape == (0, 5, 5)
    assert object_visibility(centre, probs, np.ones(SPEC.shape)).shape == (0,)


def test_object_visibility() -> None:
    centre, probs = gaussian_to_subgrid([[20.5, 1.5], [-2.0, -47.0], [20.5, 1.5]],
                                        [np.diag([9.0, 9.0]), np.diag([9.0, 9.0]), np.diag([1e-4, 1e-4])], SPEC)
    ones = np.ones(SPEC.shape)
    vis = object_visibility(centre, probs, ones)
    assert vis[0] == pytest.approx(min(1.0, probs[0].sum()))
    inside = probs[1, 2:, 2:].sum()  # grid corner: only the on-grid quarter counts
    assert vis[1] == pytest.approx(inside)
    half = np.full(SPEC.shape, 0.5)
    half[centre[2, 0], centre[2, 1]] = 0.9
    assert object_visibility(centre[2:], probs[2:], half)[0] == pytest.approx(0.9, abs=1e-4)
    assert (object_visibility(centre, probs * 3, ones) <= 1.0).all()


# --- tile visibility -------------------------------------------------------------------------------


def test_constant_visibility() -> None:
    vis = constant_visibility(SPEC, 0.7)
    check = check_tiles(SPEC)
    np.testing.assert_array_equal(vis[check], 0.7)
    np.testing.assert_array_equal(vis[~check], 0.0)


def test_no_boxes_is_constant() -> None:
    np.testing.assert_array_equal(track_visibility(SPEC, np.zeros((0, 5)), np.zeros(0), 0.8),
                                  constant_visibility(SPEC, 0.8))


def tile_vis(vis: np.ndarray, x: float, y: float) -> float:
    i, j = SPEC.tile_of([[x, y]])[0]
    return float(vis[i, j])


def test_car_ahead_shadows_behind_only() -> None:
    car = np.array([[10.0, 0.0, 0.0, 2.0, 0.9]])
    vis = track_visibility(SPEC, car, [1.0])
    assert tile_vis(vis, 30.0, 0.5) == pytest.approx(0.05)  # straight behind: fully shadowed, floored
    assert tile_vis(vis, 30.0, -0.5) == pytest.approx(0.05)
    assert tile_vis(vis, 6.5, 0.5) == 1.0  # in front
    assert tile_vis(vis, 13.5, 7.5) == 1.0  # beside
    assert tile_vis(vis, 13.5, -7.5) == 1.0
    assert tile_vis(vis, 40.0, 20.0) == 1.0  # behind but off the shadow's bearings
    assert tile_vis(vis, 10.5, 0.5) == 1.0  # the car's own tile
    assert (vis[~check_tiles(SPEC)] == 0).all()
    assert (vis <= 1.0).all()
    weak = track_visibility(SPEC, car, [0.5])
    assert tile_vis(weak, 30.0, 0.5) == pytest.approx(0.5)
    np.testing.assert_array_equal(track_visibility(SPEC, car, [0.0]), constant_visibility(SPEC))


def test_box_does_not_shadow_own_tile() -> None:
    # small box near the near edge of tile x ∈ [9, 12), y ∈ [0, 3): the tile centre (10.5, 1.5) is
    # farther than every corner of the box, so only the own-tile rule keeps it visible
    box = np.array([[9.4, 1.4, 0.3, 0.3, 0.3]])
    vis = track_visibility(SPEC, box, [1.0])
    assert tile_vis(vis, 10.5, 1.5) == 1.0
    moved = box.copy()
    moved[0, 0] = 8.6  # same bearings, now in the tile in front: the tile behind is shadowed
    assert tile_vis(track_visibility(SPEC, moved, [1.0]), 10.5, 1.5) < 1.0


def test_shadows_combine_and_sensor_box_ignored() -> None:
    cars = np.array([[10.0, 0.0, 0.0, 2.0, 0.9], [20.0, 0.0, 0.0, 2.0, 2.0]])  # both cover the tile
    vis = track_visibility(SPEC, cars, [0.5, 0.5], min_visibility=0.0)
    assert tile_vis(vis, 30.0, 0.5) == pytest.approx(0.25)
    host = np.array([[0.0, 0.0, 0.0, 2.0, 0.9]])  # contains the sensor
    np.testing.assert_array_equal(track_visibility(SPEC, host, [1.0]), constant_visibility(SPEC))
    behind = np.array([[-10.0, 0.0, np.pi, 2.0, 0.9]])  # bearing interval across ±π
    np.testing.assert_array_equal(track_visibility(SPEC, behind, [1.0]), constant_visibility(SPEC))
    with pytest.raises(ValueError):
        track_visibility(SPEC, cars, [1.0])


@settings(max_examples=100, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(-60, 80), st.floats(-60, 60), st.floats(-4, 4), st.floats(0, 8), st.floats(0, 3),
                  st.floats(0, 1)),
        max_size=12,
    )
)
def test_track_visibility_bounds_and_monotone(rows: list[tuple[float, ...]]) -> None:
    table = np.array(rows, dtype=np.float64).reshape(-1, 6)
    check = check_tiles(SPEC)
    vis = track_visibility(SPEC, table[:, :5], table[:, 5])
    assert (vis[~check] == 0).all()
    assert (vis[check] >= 0.05 - 1e-12).all() and (vis[check] <= 1.0).all()
    if len(table):  # dropping a box never lowers visibility (before the floor)
        fewer = track_visibility(SPEC, table[1:, :5], table[1:, 5], min_visibility=0.0)
        more = track_visibility(SPEC, table[:, :5], table[:, 5], min_visibility=0.0)
        assert (more <= fewer + 1e-12).all()
