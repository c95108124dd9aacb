"""VoxelJones training: features, xgboost → BT630 conversion, the reference scorer, a tiny run, and AP."""

from __future__ import annotations

import numpy as np
import pytest
import xgboost as xgb

from framework.errors import ConfigError
from framework.evaluation.bev_ap import bev_average_precision, difficulty_masks, interpolated_ap
from framework.kitti.calib import read_calibration
from framework.kitti.layout import KittiTrackingRoot, default_root
from plugins.detectors.voxeljones import booster as bo
from plugins.detectors.voxeljones import training as tr
from plugins.detectors.voxeljones import training_data as td

N_U, N_V, N_Z = td.N_U, td.N_V, td.N_Z


def random_columns(rng: np.random.Generator, n: int, density: float = 0.01) -> np.ndarray:
    """Random sparse anchor grids as column masks."""
    occ = rng.random((n, N_U, N_V, N_Z)) < density
    return td.occupancy_to_columns(occ)


def test_box_features_match_brute_force() -> None:
    rng = np.random.default_rng(0)
    cols = random_columns(rng, 20, density=0.002)
    boxes = td.random_boxes(200, rng)
    feats = td.box_features(cols, boxes)
    occ = td.columns_to_occupancy(cols)
    for a in range(len(cols)):
        for f, (u0, v0, z0, u1, v1, z1) in enumerate(boxes):
            assert feats[a, f] == int(occ[a, u0:u1, v0:v1, z0:z1].any())
    vol = (boxes[:, 3:] - boxes[:, :3]).prod(axis=1)
    assert (vol >= 8).all() and len({tuple(b) for b in boxes}) == len(boxes)


def test_reference_scorer_on_hand_made_tree() -> None:
    # One tree: root asks "anything in the front half?", then two more boxes per branch.
    splits = np.zeros((1, 8, 6), dtype=np.int64)
    splits[0, 0] = (24, 0, 0, 48, 32, 20)   # front half
    splits[0, 1] = (0, 0, 10, 48, 32, 20)   # present → anything high?
    splits[0, 2] = (0, 0, 0, 24, 32, 20)    # absent → anything in the rear half?
    splits[0, 3] = (0, 0, 0, 48, 32, 20)    # present, present → anything at all? (always yes here)
    splits[0, 4:7] = (0, 0, 0, 2, 2, 2)     # never occupied in these grids: always "absent"
    leaves = np.zeros((1, 9))
    leaves[0, :8] = np.arange(8) + 1.0      # leaf of heap node 7 + i is i + 1
    leaves[0, 8] = -100.0
    model = {"splits": splits, "leaves": leaves}
    occ = np.zeros((N_U, N_V, N_Z), dtype=bool)
    assert bo.score_anchor_grid(occ, model) == 8.0          # absent, absent, absent → node 14
    occ[30, 5, 12] = True                                    # front, high → nodes 0→1→3→7
    assert bo.score_anchor_grid(occ, model) == 1.0
    occ[:] = False
    occ[30, 5, 2] = True                                     # front, low → 0→1→4→(dummy absent)10
    assert bo.score_anchor_grid(occ, model) == 4.0
    occ[:] = False
    occ[3, 5, 2] = True                                      # rear only → 0→2→5→(dummy absent)12
    assert bo.score_anchor_grid(occ, model) == 6.0
    # the cascade threshold rejects with −50 + t
    leaves[0, 8] = 7.0
    assert bo.score_anchor_grid(occ, model) == -50.0
    assert bo.score_anchor_grid(occ, model, use_thresholds=False) == 6.0
    # the numba scorer agrees
    assert bo.tree_contributions(td.occupancy_to_columns(occ[None]), model)[0, 0] == 6.0


def test_converted_model_equals_xgboost_margin() -> None:
    rng = np.random.default_rng(1)
    cols = random_columns(rng, 600, density=0.004)
    boxes = td.random_boxes(300, rng)
    x = td.box_features(cols, boxes)
    # a label the boxes can learn, plus noise
    y = ((x[:, 0] | x[:, 1]) & ~x[:, 2]).astype(float)
    y = np.where(rng.random(len(y)) < 0.1, 1 - y, y)
    params = {"objective": "binary:logistic", "max_depth": 3, "eta": 0.4, "tree_method": "hist", "max_bin": 4,
              "base_score": 0.3, "nthread": 1, "min_child_weight": 5.0}
    weight = np.where(y > 0, 2.0, 1.0)
    b1 = xgb.train(params, xgb.DMatrix(x, label=y, weight=weight), 4)
    b2 = xgb.train(params, xgb.DMatrix(x, label=y, weight=weight), 6, xgb_model=b1)
    model = bo.booster_to_model(b2, boxes)
    assert model["splits"].shape == (10, 8, 6) and model["leaves"].shape == (10, 9)
    assert model["splits"].dtype == np.int64 and (model["splits"][:, 7] == 0).all()
    margin = b2.predict(xgb.DMatrix(x), output_margin=True).astype(np.float64)
    ref = np.array([bo.score_anchor_grid(o, model, use_thresholds=False)
                    for o in td.columns_to_occupancy(cols[:60])])
    # xgboost sums in float32: the margin is exact up to float32 rounding of the running sum
    tol = 4 * np.finfo(np.float32).eps * (1 + np.abs(margin[:60])) * len(model["leaves"])
    assert (np.abs(ref - margin[:60]) <= tol).all()
    assert np.abs(ref - margin[:60]).max() < 1e-5
    # routing is discrete: every sample reaches the same leaf in every tree
    check = bo.conversion_error(b2, model, cols, x)
    assert check["leaf_mismatch_fraction"] == 0.0
    assert check["max_abs_margin_diff"] < 1e-5


def test_early_leaf_is_duplicated_down() -> None:
    tree = {"nodeid": 0, "split": "f3", "split_condition": 1, "yes": 1, "no": 2, "missing": 2, "children": [
        {"nodeid": 1, "leaf": -0.5},
        {"nodeid": 2, "split": "f1", "split_condition": 1, "yes": 3, "no": 4, "missing": 4, "children": [
            {"nodeid": 3, "leaf": 0.25}, {"nodeid": 4, "leaf": 1.0}]}]}
    heap = bo.heap_tree(tree)
    # root present (f3 = 1) → "no" child 2 → heap 1; its present child (f1 = 1) is "no" = leaf 4
    assert heap.features.tolist() == [3, 1, -1, -1, -1, -1, -1]
    assert heap.leaf_values.tolist() == [1.0, 1.0, 0.25, 0.25, -0.5, -0.5, -0.5, -0.5]
    assert heap.leaf_ids.tolist() == [4, 4, 3, 3, 1, 1, 1, 1]


def test_cascade_thresholds_cull_about_half_a_percent_per_tree() -> None:
    rng = np.random.default_rng(2)
    cum = np.cumsum(rng.normal(0.3, 1.0, (4000, 10)), axis=1)
    thr = bo.cascade_thresholds(cum, 0.005)
    alive = np.ones(len(cum), dtype=bool)
    for t in range(10):
        before = alive.sum()
        alive &= cum[:, t] >= thr[t]
        assert 0 <= before - alive.sum() <= 0.005 * len(cum) + 1
    assert alive.mean() > 0.94


def test_voxelise_places_points_in_the_anchor_frame() -> None:
    spec = td.GROUND_GRID
    planes = np.zeros((*spec.shape, 4))
    planes[..., 2] = 1.0
    planes[..., 3] = -1.65                        # flat ground at z = −1.65
    pts = np.array([[10.0 + 1.01, 5.0 + 0.51, -1.65 + 1.03]])   # 1.01 m ahead, 0.51 m left, 1.03 m high
    frame = td.points_from_bev(pts, planes, spec)
    cols = td.voxelise(frame, [[10.0, 5.0, 0.0, 0.0]])
    occ = td.columns_to_occupancy(cols)[0]
    assert np.argwhere(occ).tolist() == [[24 + 8, 16 + 4, 7]]
    # heading π/2: the point is now 1.01 m to the right and 0.51 m ahead
    occ = td.columns_to_occupancy(td.voxelise(frame, [[10.0, 5.0, np.pi / 2, 0.0]]))[0]
    assert np.argwhere(occ).tolist() == [[24 + 4, 16 - 9, 7]]


def test_malformed_training_arguments_raise_value_error_and_bad_settings_config_error() -> None:
    root = default_root()
    calib = read_calibration(KittiTrackingRoot(root).calib_path(10))
    with pytest.raises(ValueError):
        td.prepare_frame(np.zeros((10, 2), dtype=np.float32), calib)
    with pytest.raises(ValueError):
        td.prepare_frame(np.full((10, 4), np.nan, dtype=np.float32), calib)
    with pytest.raises(ValueError):
        td.box_features(np.zeros((3, 48, 32), dtype=np.int32), np.array([[0, 0, 0, 49, 1, 1]]))
    with pytest.raises(ValueError):
        bo.score_anchor_grid(np.zeros((48, 32, 19), dtype=bool), {"splits": np.zeros((1, 8, 6)),
                                                                  "leaves": np.zeros((1, 9))})
    with pytest.raises(ConfigError, match="evaluated scenes"):
        tr.train_voxeljones(root, None, sequences=(3, 10))
    with pytest.raises(ConfigError):
        tr.train_voxeljones(root, None, frames_step=0)
    with pytest.raises(ConfigError, match="unknown option"):
        tr.train_voxeljones(root, None, n_trees=5)


def test_tiny_training_run_beats_chance(tmp_path) -> None:
    out = tmp_path / "vj.npz"
    stats = tr.train_voxeljones(default_root(), out, frames_step=15, sequences=(10, 11), val_sequences=(11,),
                                n_features=400, grids_per_frame=20, negatives_per_frame=30)
    assert stats["auc_val"] > 0.8
    assert stats["positives_coarse_train"] > 20 and stats["negatives_hard_train"] > 0
    assert stats["conversion"]["leaf_mismatch_fraction"] == 0.0
    with np.load(out) as data:
        assert sorted(data.files) == ["leaves", "splits"]
        assert data["splits"].shape == (30, 8, 6) and data["splits"].dtype == np.int64
        assert data["leaves"].shape == (30, 9) and data["leaves"].dtype == np.float64
        assert (data["splits"][:, 7] == 0).all()
    assert (tmp_path / "vj.json").is_file()


# ---------------------------------------------------------------------------------------------------
# AP
# ---------------------------------------------------------------------------------------------------

def _cars() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    boxes = np.array([[10.0, 0.0, 0.0, 2.0, 0.9], [20.0, 5.0, 0.3, 2.1, 0.85], [30.0, -6.0, 1.0, 2.0, 0.8],
                      [15.0, 8.0, 0.0, 2.0, 0.9]])
    levels = difficulty_masks([0.0, 0.2, 0.4, 0.0], [0, 1, 2, 3], [50.0, 30.0, 26.0, 60.0])
    ignore = np.array([False, False, False, False])
    return boxes, levels, ignore


def test_difficulty_masks_are_cumulative() -> None:
    _, levels, _ = _cars()
    assert levels.tolist() == [[True, True, True], [False, True, True], [False, False, True],
                               [False, False, False]]


def test_ap_perfect_and_empty_detections() -> None:
    boxes, levels, ignore = _cars()
    perfect = bev_average_precision([(boxes, levels, ignore, boxes, np.array([0.9, 0.8, 0.7, 0.6]))])
    assert perfect["easy"] == perfect["moderate"] == perfect["hard"] == 1.0
    assert perfect["n_gt"] == {"easy": 1, "moderate": 2, "hard": 3}
    none = bev_average_precision([(boxes, levels, ignore, np.zeros((0, 5)), np.zeros(0))])
    assert none["easy"] == none["moderate"] == none["hard"] == 0.0
    # a false positive ranked above everything halves the precision at every recall
    fp = np.vstack([boxes, [[40.0, 0.0, 0.0, 2.0, 0.9]]])
    worse = bev_average_precision([(boxes, levels, ignore, fp, np.array([0.9, 0.8, 0.7, 0.6, 0.95]))])
    assert worse["easy"] == pytest.approx(0.5)
    # a box shifted by 1 m along its length (IoU 0.6) does not match at 0.7
    shifted = boxes.copy()
    shifted[0, 0] += 1.0
    assert bev_average_precision([(boxes, levels, ignore, shifted[:1], [1.0])])["easy"] == 0.0


def test_ap_dont_care_boxes_are_neither_tp_nor_fn() -> None:
    boxes, levels, ignore = _cars()
    ignore = ignore.copy()
    ignore[1] = True                       # e.g. a Van: detecting it costs nothing, missing it neither
    det = boxes[[0, 1, 2]]
    result = bev_average_precision([(boxes, levels, ignore, det, np.array([0.5, 0.9, 0.4]))])
    assert result["hard"] == 1.0 and result["n_gt"]["hard"] == 2


def test_interpolated_ap_points() -> None:
    # one of two boxes found, first in the ranking: R40 = 20/40, R11 = 6/11 (r = 0 .. 0.5)
    assert interpolated_ap(np.array([True]), np.array([1.0]), 2, 40) == pytest.approx(0.5)
    assert interpolated_ap(np.array([True]), np.array([1.0]), 2, 11) == pytest.approx(6 / 11)
    with pytest.raises(ValueError, match=r"gt_boxes must have shape \(N, 5\)"):  # a caller's bug, not input
        bev_average_precision([(np.zeros((1, 4)), [[1, 1, 1]], [False], np.zeros((0, 5)), [])])
