"""Exact box overlap (framework.geometry.iou) against a shapely oracle and hand-computed cases.

Why shapely: GEOS clips polygons independently of our code, so agreement to 1e-7 on random boxes
is evidence that the numba clipping, the 3-D extension and the convex hull are right.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import example, given, settings
from hypothesis import strategies as st

from framework.geometry.bev import bev_corners
from framework.geometry.iou import (
    bev_intersection_matrix,
    bev_iou_matrix,
    bev_iou_pairs,
    giou3d_matrix,
    iou3d_matrix,
)

TOL = 1e-7
FAST = settings(max_examples=200, deadline=None)

coordinate = st.floats(-6.0, 6.0, allow_nan=False)
heading = st.floats(-math.pi, math.pi, allow_nan=False)
half_size = st.floats(0.05, 3.0, allow_nan=False)
box_row = st.tuples(coordinate, coordinate, heading, half_size, half_size)
box_set = st.lists(box_row, min_size=1, max_size=5).map(lambda rows: np.array(rows, dtype=np.float64))
height_row = st.tuples(st.floats(-2.0, 2.0, allow_nan=False), st.floats(0.05, 2.0, allow_nan=False))


@st.composite
def boxes_3d(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """BEV rows plus centre heights and half heights of equal length."""
    bev = draw(box_set)
    heights = np.array(draw(st.lists(height_row, min_size=len(bev), max_size=len(bev))), dtype=np.float64)
    return bev, heights[:, 0], heights[:, 1]


def _polygons(bev: np.ndarray) -> np.ndarray:
    return shapely.polygons(bev_corners(bev))


#: Shapely's overlay on a fixed precision grid. Why: its floating-point overlay can lose an intersection
#: whose edges are collinear (two boxes of one centre and heading, one longer: GEOS returns the two corner
#: points, area 0, for an overlap of 4.05 m²). Snap-rounding to 1e-12 m is robust and moves the area by
#: ~1e-11 m², far below the tolerance TOL.
ORACLE_GRID = 1e-12


def _oracle_intersection(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return shapely.area(shapely.intersection(_polygons(a)[:, None], _polygons(b)[None, :], grid_size=ORACLE_GRID))


def _oracle_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    pa, pb = _polygons(a)[:, None], _polygons(b)[None, :]
    return (shapely.area(shapely.intersection(pa, pb, grid_size=ORACLE_GRID))
            / shapely.area(shapely.union(pa, pb, grid_size=ORACLE_GRID)))


def _oracle_3d(a: tuple, b: tuple, generalized: bool) -> np.ndarray:
    (a_bev, a_z, a_hh), (b_bev, b_z, b_hh) = a, b
    pa, pb = _polygons(a_bev)[:, None], _polygons(b_bev)[None, :]
    top_a, bot_a = (a_z + a_hh)[:, None], (a_z - a_hh)[:, None]
    top_b, bot_b = (b_z + b_hh)[None, :], (b_z - b_hh)[None, :]
    overlap_h = np.maximum(0.0, np.minimum(top_a, top_b) - np.maximum(bot_a, bot_b))
    inter = shapely.area(shapely.intersection(pa, pb, grid_size=ORACLE_GRID)) * overlap_h
    union = shapely.area(pa) * 2 * a_hh[:, None] + shapely.area(pb) * 2 * b_hh[None, :] - inter
    iou = inter / union
    if not generalized:
        return iou
    enclosing = shapely.area(shapely.convex_hull(shapely.union(pa, pb, grid_size=ORACLE_GRID))) * (
        np.maximum(top_a, top_b) - np.minimum(bot_a, bot_b))
    return iou - (enclosing - union) / enclosing


def _box(x: float = 0.0, y: float = 0.0, h: float = 0.0, hl: float = 0.5, hw: float = 0.5) -> np.ndarray:
    return np.array([[x, y, h, hl, hw]], dtype=np.float64)


# --- random boxes against shapely -------------------------------------------------------------


# Each property test checks several outputs per draw: hypothesis's own cost (~3 ms a draw) dominates
# the run time, so sharing draws keeps the default run fast at 200 examples a test.


@FAST
@given(box_set, box_set)
def test_bev_iou_matches_shapely_and_is_symmetric(a: np.ndarray, b: np.ndarray) -> None:
    np.testing.assert_allclose(bev_intersection_matrix(a, b), _oracle_intersection(a, b), rtol=0, atol=TOL)
    iou = bev_iou_matrix(a, b)
    np.testing.assert_allclose(iou, _oracle_iou(a, b), rtol=0, atol=TOL)
    np.testing.assert_allclose(iou, bev_iou_matrix(b, a).T, rtol=0, atol=1e-12)


@FAST
@given(boxes_3d(), boxes_3d())
def test_iou3d_and_giou3d_match_shapely_and_are_symmetric(a: tuple, b: tuple) -> None:
    iou = iou3d_matrix(*a, *b)
    giou = giou3d_matrix(*a, *b)
    np.testing.assert_allclose(iou, _oracle_3d(a, b, generalized=False), rtol=0, atol=TOL)
    np.testing.assert_allclose(giou, _oracle_3d(a, b, generalized=True), rtol=0, atol=TOL)
    np.testing.assert_allclose(iou, iou3d_matrix(*b, *a).T, rtol=0, atol=1e-12)
    np.testing.assert_allclose(giou, giou3d_matrix(*b, *a).T, rtol=0, atol=1e-12)
    assert np.all((giou >= -1.0) & (giou <= iou + 1e-12))


@FAST
@given(box_row, st.floats(-1e-9, 1e-9), st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(0.5, 1.5))
@example(row=(0.0, 1e-06, 1.12109375, 1.25, 1.0), dh=0.0, dx=0.0, dy=0.0, scale=0.8094766532098404)  # collinear edges
def test_intersection_nearly_parallel_edges_matches_shapely(row: tuple, dh: float, dx: float, dy: float,
                                                            scale: float) -> None:
    # Headings a hair apart make clip edges nearly parallel to subject edges: the hard case for clipping.
    a = np.array([row])
    b = np.array([[row[0] + dx, row[1] + dy, row[2] + dh, row[3] * scale, row[4]]])
    np.testing.assert_allclose(bev_intersection_matrix(a, b), _oracle_intersection(a, b), rtol=0, atol=TOL)
    assert np.all(np.isfinite(bev_iou_matrix(a, b)))


@FAST
@given(box_set)
def test_iou_identical_boxes_is_one(a: np.ndarray) -> None:
    z, hh = np.zeros(len(a)), np.ones(len(a))
    np.testing.assert_allclose(np.diag(bev_iou_matrix(a, a)), 1.0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(bev_iou_pairs(a, a), 1.0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.diag(iou3d_matrix(a, z, hh, a, z, hh)), 1.0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.diag(giou3d_matrix(a, z, hh, a, z, hh)), 1.0, rtol=0, atol=1e-9)
    # Same draw, other subject: paired IoU must equal the matrix diagonal.
    b = a[::-1].copy()
    np.testing.assert_allclose(bev_iou_pairs(a, b), np.diag(bev_iou_matrix(a, b)), rtol=0, atol=1e-15)


# --- hand-computed cases ----------------------------------------------------------------------


def test_bev_iou_unit_squares_offset_by_half_is_one_third() -> None:
    # Overlap 0.5 · 1, union 1 + 1 - 0.5.
    assert bev_iou_matrix(_box(), _box(x=0.5))[0, 0] == pytest.approx(1 / 3, abs=1e-12)
    assert bev_intersection_matrix(_box(), _box(y=-0.5))[0, 0] == pytest.approx(0.5, abs=1e-12)


def test_bev_iou_rotated_square_inside_square_is_area_ratio() -> None:
    # A unit square turned 45° has half-diagonal √2/2 ≈ 0.707 < 1, so it lies inside the 2×2 square.
    inner = _box(h=math.pi / 4)
    outer = _box(hl=1.0, hw=1.0)
    assert bev_intersection_matrix(inner, outer)[0, 0] == pytest.approx(1.0, abs=1e-12)
    assert bev_iou_matrix(inner, outer)[0, 0] == pytest.approx(0.25, abs=1e-12)


def test_bev_intersection_square_and_diamond_is_octagon() -> None:
    # Unit square vs the same square turned 45°: a regular octagon of area 2(√2 - 1) (side 1).
    assert bev_intersection_matrix(_box(), _box(h=math.pi / 4))[0, 0] == pytest.approx(2 * (math.sqrt(2) - 1), 1e-12)


def test_bev_iou_disjoint_boxes_is_zero() -> None:
    assert bev_iou_matrix(_box(), _box(x=1.5))[0, 0] == 0.0
    # Centres close enough to skip the fast path, yet the rotated box still misses the square.
    assert bev_iou_matrix(_box(), _box(x=1.3, y=1.3, h=math.pi / 4, hl=1.0, hw=0.1))[0, 0] == 0.0


def test_bev_iou_touching_boxes_is_zero() -> None:
    assert bev_iou_matrix(_box(), _box(x=1.0))[0, 0] == pytest.approx(0.0, abs=1e-15)


def test_bev_iou_contained_box_is_area_ratio() -> None:
    small = _box(x=0.3, y=-0.2, h=0.4, hl=0.2, hw=0.1)
    big = _box(h=0.1, hl=2.0, hw=1.5)
    assert bev_iou_matrix(small, big)[0, 0] == pytest.approx(0.08 / 12.0, abs=1e-12)


def test_bev_iou_identical_boxes_far_from_origin_is_one() -> None:
    box = _box(x=1e4, y=-3e3, h=2.1, hl=2.0, hw=0.9)
    assert bev_iou_matrix(box, box)[0, 0] == pytest.approx(1.0, abs=1e-9)


def test_iou3d_half_vertical_overlap_is_one_third() -> None:
    box = _box(hl=1.0, hw=1.0)
    iou = iou3d_matrix(box, [0.0], [1.0], box, [1.0], [1.0])[0, 0]
    assert iou == pytest.approx(1 / 3, abs=1e-12)


def test_iou3d_vertically_disjoint_is_zero() -> None:
    box = _box()
    assert iou3d_matrix(box, [0.0], [0.5], box, [2.0], [0.5])[0, 0] == 0.0


def test_giou3d_stacked_gap_is_negative_gap_fraction() -> None:
    # Unit cubes stacked with a gap of 1: U = 2, C = 3 (hull is the square, height 3), GIoU = -1/3.
    box = _box()
    assert giou3d_matrix(box, [0.0], [0.5], box, [2.0], [0.5])[0, 0] == pytest.approx(-1 / 3, abs=1e-12)


def test_giou3d_side_by_side_disjoint_is_negative() -> None:
    # Unit cubes along x with a gap of 1: hull 3 × 1, C = 3, U = 2 → -1/3.
    box = _box()
    assert giou3d_matrix(box, [0.0], [0.5], _box(x=2.0), [0.0], [0.5])[0, 0] == pytest.approx(-1 / 3, abs=1e-12)


# --- degenerate and empty inputs --------------------------------------------------------------


def test_iou_zero_width_box_is_zero_not_nan() -> None:
    flat = _box(hw=0.0)
    normal = _box(h=0.3)
    for matrix in (bev_iou_matrix(flat, normal), bev_iou_matrix(flat, flat), bev_intersection_matrix(flat, normal),
                   bev_iou_pairs(flat, flat)):
        assert np.all(matrix == 0.0)
    z, hh = np.zeros(1), np.ones(1)
    assert iou3d_matrix(flat, z, hh, flat, z, hh)[0, 0] == 0.0
    g = giou3d_matrix(flat, z, hh, normal, z, hh)
    assert np.all(np.isfinite(g)) and g[0, 0] <= 0.0
    assert giou3d_matrix(flat, z, hh, flat, z, hh)[0, 0] == -1.0


def test_iou3d_zero_height_box_is_zero_not_nan() -> None:
    box = _box()
    assert iou3d_matrix(box, [0.0], [0.0], box, [0.0], [0.0])[0, 0] == 0.0
    assert np.isfinite(giou3d_matrix(box, [0.0], [0.0], box, [0.0], [0.0])[0, 0])


@pytest.mark.parametrize(("n", "m"), [(0, 0), (0, 3), (3, 0)])
def test_matrices_empty_inputs_have_shape_n_by_m(n: int, m: int) -> None:
    rng = np.random.default_rng(0)
    a = np.column_stack([rng.normal(size=(n, 3)), rng.uniform(0.5, 2, size=(n, 2))])
    b = np.column_stack([rng.normal(size=(m, 3)), rng.uniform(0.5, 2, size=(m, 2))])
    za, zb = np.zeros(n), np.zeros(m)
    for out in (bev_intersection_matrix(a, b), bev_iou_matrix(a, b), iou3d_matrix(a, za, za + 1, b, zb, zb + 1),
                giou3d_matrix(a, za, za + 1, b, zb, zb + 1)):
        assert out.shape == (n, m)
        assert out.dtype == np.float64
    assert bev_iou_pairs(np.zeros((0, 5)), []).shape == (0,)


def test_matrices_bad_shapes_raise_value_error() -> None:
    """Wrong shapes are the caller's bug: a plain ValueError (with its traceback), not a user-input error."""
    with pytest.raises(ValueError, match=r"must have shape \(N, 5\)"):
        bev_iou_matrix(np.zeros((2, 4)), np.zeros((1, 5)))
    with pytest.raises(ValueError, match="equal counts"):
        bev_iou_pairs(np.zeros((2, 5)), np.zeros((1, 5)))
    with pytest.raises(ValueError, match="rows but its boxes have"):
        iou3d_matrix(np.zeros((2, 5)), np.zeros(1), np.zeros(2), np.zeros((1, 5)), np.zeros(1), np.zeros(1))
