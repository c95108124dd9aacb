"""VoxelJones detector: model validation and point frame, the real-frame check, determinism, tile masks, no lidar."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from framework.errors import ConfigError, InputError
from framework.kitti.lidar import read_velodyne
from framework.lidar.objects import object_paths, read_object_calibration
from framework.lidar.points import velodyne_to_bev
from framework.plugins import build_registry
from framework.types import RECT_TO_BEV, FrameInputs
from plugins.detectors.voxeljones.check import CUT_TO_CAMERA, detector_check, sweep_coverage
from plugins.detectors.voxeljones.detector import (
    VoxelJones,
    VoxelJonesParams,
    model_points,
    score_to_probability,
    to_label_frame,
)
from plugins.detectors.voxeljones.model import BT630_DIGEST, MODEL_DIR, arrays_digest, load_model
from plugins.detectors.voxeljones.voxels import (
    build_integral,
    clear_grid,
    compress_axes,
    fill_grid,
    group_points,
    needed_tiles,
    point_layers,
    prepare_points,
)

ROOT = Path(__file__).resolve().parents[2]
OBJECT_ROOT = ROOT / "data" / "kitti_object"
BT630 = MODEL_DIR / "BT630.npz"


@pytest.fixture(scope="module")
def detector() -> VoxelJones:
    return VoxelJones(VoxelJonesParams())


@pytest.fixture(scope="module")
def frame4() -> tuple[np.ndarray, FrameInputs, object]:
    paths = object_paths(OBJECT_ROOT, 4)
    calib = read_object_calibration(OBJECT_ROOT, 4)
    lidar = read_velodyne(paths["velodyne"])
    return velodyne_to_bev(lidar, calib), FrameInputs(4, np.eye(4), np.zeros((0, 4, 4)), lidar), calib


def test_bt630_loads_with_spec_facts() -> None:
    model = load_model("bt630")
    assert model.n_trees == 30 and model.n_coarse == 10
    assert model.thresholds[0] == pytest.approx(0.45, abs=1e-3)
    assert model.thresholds[29] == pytest.approx(-2.764, abs=1e-3)
    # remaps of SPEC §4.2: backward x' = 48 − u (lo/hi swap), left y' = 40 − u
    g = model.grid_boxes
    assert (g[1][..., 0] == 48 - model.boxes[..., 3]).all() and (g[2][..., 1] == 40 - model.boxes[..., 3]).all()


def _write(path: Path, **arrays: np.ndarray) -> Path:
    np.savez(path, **arrays)
    return path


def test_malformed_models_raise_input_error_naming_the_file(tmp_path: Path) -> None:
    with np.load(BT630) as m:
        splits, leaves = m["splits"], m["leaves"]
    bad_leaves = leaves.copy()
    bad_leaves[3, 2] = np.nan
    bad_box = splits.copy()
    bad_box[0, 0, 3] = 49  # u_hi beyond the 48-voxel anchor box
    cases = {
        "missing.npz": {"splits": splits},
        "shape.npz": {"splits": splits[:, :7], "leaves": leaves},
        "dtype.npz": {"splits": splits.astype(np.float64), "leaves": leaves},
        "nan.npz": {"splits": splits, "leaves": bad_leaves},
        "range.npz": {"splits": bad_box, "leaves": leaves},
    }
    for name, arrays in cases.items():
        path = _write(tmp_path / name, **arrays)
        with pytest.raises(InputError, match=name):
            load_model(path)
    with pytest.raises(InputError, match="not found"):
        VoxelJones(VoxelJonesParams(model=str(tmp_path / "absent.npz")))


def test_compressed_integral_matches_dense_counts() -> None:
    rng = np.random.default_rng(3)
    masks = np.zeros((72, 72), np.int32)
    idx = rng.integers(0, 72, (60, 2))
    masks[idx[:, 0], idx[:, 1]] = rng.integers(1, 1 << 20, 60)
    cx, cy = np.zeros(73, np.int64), np.zeros(73, np.int64)
    volume = np.empty(73 * 73 * 21, np.int32)
    compress_axes(masks, cx, cy)
    sx = build_integral(masks, cx, cy, volume, np.zeros(21, np.int32), np.zeros(72, np.int64))
    occupancy = ((masks[..., None] >> np.arange(20)) & 1).astype(bool)
    for _ in range(200):
        lo = rng.integers(0, [72, 72, 20])
        hi = lo + rng.integers(0, [72, 72, 20] - lo + 1)
        x0, x1, y0, y1 = cx[lo[0]], cx[hi[0]], cy[lo[1]], cy[hi[1]]
        v = volume.reshape(-1)
        count = sum(s * v[a * sx + b * 21 + z] for a, sa in ((x1, 1), (x0, -1)) for b, sb in ((y1, 1), (y0, -1))
                    for z, sz in ((hi[2], 1), (lo[2], -1)) for s in [sa * sb * sz])
        assert count == occupancy[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]].sum()


def test_fill_grid_ranks_match_compress_axes_and_clear_restores_zero() -> None:
    """The rank maps written while filling equal a full pass over the grid; clearing undoes the fill."""
    rng = np.random.default_rng(4)
    n = 400
    px, py = rng.uniform(-6, 6, n), rng.uniform(-6, 6, n)
    bits = (np.int32(1) << rng.integers(0, 20, n)).astype(np.int32)
    masks = np.zeros((72, 72), np.int32)
    cx, cy, cell = np.zeros(73, np.int64), np.zeros(73, np.int64), np.zeros(n, np.int64)
    landed = fill_grid(px, py, bits, n, np.cos(0.3), np.sin(0.3), masks, cx, cy, cell)
    assert 0 < landed < n  # the ±6 m square reaches beyond the 9 m grid
    # the same fill written point by point
    gx = np.floor(8 * (np.cos(0.3) * px + np.sin(0.3) * py)).astype(int) + 36
    gy = np.floor(8 * (np.cos(0.3) * py - np.sin(0.3) * px)).astype(int) + 36
    inside = (gx >= 0) & (gx < 72) & (gy >= 0) & (gy < 72)
    expected = np.zeros((72, 72), np.int32)
    np.bitwise_or.at(expected, (gx[inside], gy[inside]), bits[inside])
    np.testing.assert_array_equal(masks, expected)
    assert landed == inside.sum()
    ref_x, ref_y = np.zeros(73, np.int64), np.zeros(73, np.int64)
    compress_axes(masks, ref_x, ref_y)
    np.testing.assert_array_equal(cx, ref_x)
    np.testing.assert_array_equal(cy, ref_y)
    clear_grid(masks, cx)
    assert not masks.any()


def test_point_layers_and_grouping_match_the_plain_rules(frame4: tuple) -> None:
    """Tall counts, voxel layers and the per-tile grouping equal their numpy forms; a subset groups the same points."""
    points = np.ascontiguousarray(frame4[0])
    rng = np.random.default_rng(5)
    planes = np.zeros((20, 32, 4))
    planes[..., :3] = [0.01, -0.02, 1.0]
    planes[..., 3] = rng.uniform(-1.8, -1.5, (20, 32))
    kept, code, counts, tall = point_layers(points, planes, 0.0, -48.0, 3.0, 0.25)
    i, j = np.floor(points[:, 0] / 3.0).astype(int), np.floor((points[:, 1] + 48.0) / 3.0).astype(int)
    inside = (i >= 0) & (i < 20) & (j >= 0) & (j < 32)
    p = planes[i[inside], j[inside]]
    h = p[:, 0] * points[inside, 0] + p[:, 1] * points[inside, 1] + p[:, 2] * points[inside, 2] - p[:, 3]
    expected_tall = np.zeros((20, 32))
    np.add.at(expected_tall, (i[inside][h > 0.25], j[inside][h > 0.25]), 1.0)
    np.testing.assert_array_equal(tall, expected_tall)
    k = np.floor(8.0 * h).astype(int) - 1
    band = (k >= 0) & (k < 20)
    np.testing.assert_array_equal(kept, np.flatnonzero(inside)[band])
    np.testing.assert_array_equal(code, (i[inside] * 32 + j[inside])[band] * 20 + k[band])
    np.testing.assert_array_equal(counts, np.bincount(code // 20, minlength=640))
    xs, ys, ks, start = prepare_points(points, planes, 0.0, -48.0, 3.0)
    order = np.argsort(code // 20, kind="stable")  # by tile, sweep order within a tile
    np.testing.assert_array_equal(np.column_stack([xs, ys]), points[kept[order], :2])
    np.testing.assert_array_equal(ks, code[order] % 20)
    np.testing.assert_array_equal(np.diff(start), counts)
    tiles = np.zeros((20, 32), dtype=bool)
    tiles[10, 16] = True
    needed = needed_tiles(tiles)
    assert needed.reshape(20, 32)[8:13, 14:19].all() and needed.sum() == 25
    sx, sy, sk, s_start = group_points(points, kept, code, counts, needed)
    assert len(sy) == len(sx)
    for t in np.flatnonzero(needed):  # a needed tile holds exactly its points, in the same order
        np.testing.assert_array_equal(sx[s_start[t]:s_start[t + 1]], xs[start[t]:start[t + 1]])
        np.testing.assert_array_equal(sk[s_start[t]:s_start[t + 1]], ks[start[t]:start[t + 1]])
    assert s_start[-1] == sum(start[t + 1] - start[t] for t in np.flatnonzero(needed)) > 0


def test_probability_mapping() -> None:
    p = score_to_probability(np.array([-40.0, -3.5, -2.8, 0.0, 10.0]))
    np.testing.assert_allclose(p, [0.01, 0.06125, 1 / (1 + np.exp(3.296)), 1 / (1 + np.e), 0.99])


def test_real_frames_recall_and_check_json(tmp_path: Path) -> None:
    report = detector_check("voxeljones", OBJECT_ROOT, tmp_path)
    assert (tmp_path / "detector_check.json").is_file()
    # Measured (BT630, unrectified points, all eight embedded frames 000000-000005, 000050, 000134): 9 hard
    # cars in the check tiles (frames 2, 3, 4: one each; 50 and 134: three each), recall 7/9 at IoU 0.5 and
    # 5/9 at IoU 0.7, 9 false positives above p = 0.1 (4 of them on 000134). The floors allow one more miss
    # at each IoU (a car moves recall by 1/9) and three more false positives. All eight frames are in
    # BT630's training split, so this checks the port (a faithful cascade must find what the model was
    # trained on), not generalisation.
    assert report["frames"] == [0, 1, 2, 3, 4, 5, 50, 134]
    assert report["hard_cars"] == 9
    assert report["recall_iou50"] >= 6 / 9 - 1e-9
    assert report["recall_iou70"] >= 4 / 9 - 1e-9
    assert report["false_positives"] <= 12
    assert report["heading_agree_mod_2pi"] == 1.0
    assert report["frames_in_bt630_train_split"] == [0, 1, 2, 3, 4, 5, 50, 134]
    # 000134 holds only the points inside the camera image (max |azimuth| 41.1 deg); the others are full sweeps
    assert report["frames_cut_to_camera_view"] == [134]
    coverage = {f["frame"]: f["coverage"] for f in report["per_frame"]}
    assert coverage.pop(134) == CUT_TO_CAMERA and set(coverage.values()) == {"full sweep"}
    assert "unrectified points" in report["provenance"]


def test_sweep_coverage_reads_the_azimuth() -> None:
    angles = np.radians(np.array([-40.0, 0.0, 40.0]))
    cut = np.column_stack([np.cos(angles), np.sin(angles)]) * 10
    assert sweep_coverage(cut) == (CUT_TO_CAMERA, pytest.approx(40.0))
    assert sweep_coverage(np.vstack([cut, [[0.0, 5.0]]]))[0] == "front half"  # 90 deg
    assert sweep_coverage(np.vstack([cut, [[-5.0, 0.1]]]))[0] == "full sweep"


def test_point_frame_of_the_models(tmp_path: Path) -> None:
    """BT630 wants unrectified points (the authors' training frame); other models rectified, unless they say."""
    assert load_model("bt630").point_frame == "unrectified"
    assert load_model(MODEL_DIR / "persistbench_vj.npz").point_frame == "rectified"
    with np.load(BT630) as m:
        splits, leaves = m["splits"], m["leaves"]
    assert arrays_digest(splits, leaves) == BT630_DIGEST
    assert load_model(_write(tmp_path / "declared.npz", splits=splits, leaves=leaves,
                             point_frame=np.array("rectified"))).point_frame == "rectified"
    retrained = leaves.copy()
    retrained[0, 0] += 1e-3  # any other model without the key: rectified, what training.py trains on
    assert load_model(_write(tmp_path / "other.npz", splits=splits, leaves=retrained)).point_frame == "rectified"
    with pytest.raises(InputError, match=r"bad_frame\.npz.*'point_frame'.*'camera'"):
        load_model(_write(tmp_path / "bad_frame.npz", splits=splits, leaves=leaves, point_frame=np.array("camera")))
    assert VoxelJones(VoxelJonesParams()).point_frame == "unrectified"
    assert VoxelJones(VoxelJonesParams(point_frame="rectified")).point_frame == "rectified"
    with pytest.raises(ConfigError, match="point_frame"):
        VoxelJones(VoxelJonesParams(point_frame="camera"))


def test_unrectified_points_and_label_frame_heights(frame4: tuple) -> None:
    """Unrectified points leave out R0_rect; the boxes' heights are turned back by it, x/y/heading kept."""
    rect_points, inputs, calib = frame4
    unrect = model_points(inputs.lidar, calib, "unrectified")
    r0 = RECT_TO_BEV[:3, :3] @ calib.R0_rect @ RECT_TO_BEV[:3, :3].T
    np.testing.assert_allclose(unrect @ r0.T, rect_points, atol=1e-4)
    np.testing.assert_array_equal(model_points(inputs.lidar, calib, "rectified"), rect_points)
    bev = np.array([[20.0, 5.0, 0.3, 2.0, 0.88]])
    z = np.array([-0.8])
    same = to_label_frame(bev, z, np.array([0.85]), calib, "rectified")
    assert same.z[0] == -0.8 and np.array_equal(same.bev, bev)
    turned = to_label_frame(bev, z, np.array([0.85]), calib, "unrectified")
    np.testing.assert_array_equal(turned.bev, bev)
    assert turned.z[0] == pytest.approx((r0 @ [20.0, 5.0, -0.8])[2])
    assert to_label_frame(bev, z, np.array([0.85]), None, "unrectified").z[0] == -0.8


def test_same_sweep_same_detections(detector: VoxelJones, frame4: tuple) -> None:
    _, inputs, calib = frame4
    detector.set_calibration(calib)
    a, b = detector.detect(inputs), detector.detect(inputs)
    np.testing.assert_array_equal(a.boxes.bev, b.boxes.bev)
    np.testing.assert_array_equal(a.score, b.score)
    assert len(a) >= 2


def test_tile_mask_processes_fewer_tiles_and_only_masked_detections(detector: VoxelJones, frame4: tuple) -> None:
    points, _, _ = frame4
    full = detector.detect_bev(points, 4)
    n_full = detector.tiles_processed
    assert n_full == 268
    # mask the tile of the strongest detection and a band of tiles around it
    tile = full.extras["tile"][int(np.argmax(full.score))]
    mask = np.zeros((20, 32), dtype=bool)
    mask[tile[0] - 1:tile[0] + 2, tile[1] - 1:tile[1] + 2] = True
    part = detector.detect_bev(points, 4, tile_mask=mask)
    assert detector.tiles_processed < n_full and detector.tiles_processed == int((mask & detector.check_tiles).sum())
    assert len(part) >= 1 and mask[part.extras["tile"][:, 0], part.extras["tile"][:, 1]].all()
    assert part.score.max() == full.score.max()
    empty = detector.detect_bev(points, 4, tile_mask=np.zeros((20, 32), dtype=bool))
    assert detector.tiles_processed == 0 and len(empty) == 0


def test_bad_noise_std_is_a_config_error_and_a_misshapen_tile_mask_a_value_error(detector: VoxelJones,
                                                                                    frame4: tuple) -> None:
    with pytest.raises(ConfigError, match=r"detector\.noise_std"):
        VoxelJones(VoxelJonesParams(noise_std=[0.3, 0.3]))
    with pytest.raises(ValueError, match="tile mask must have shape"):
        detector.detect_bev(frame4[0], 4, tile_mask=np.zeros((3, 3), dtype=bool))


def test_no_lidar_is_a_config_error(detector: VoxelJones) -> None:
    with pytest.raises(ConfigError, match="needs lidar"):
        detector.detect(FrameInputs(0, np.eye(4), np.zeros((0, 4, 4))))


def test_registered_plugin_requires_lidar() -> None:
    spec = build_registry().get("detector", "voxeljones")
    assert spec.requires(spec.make_params({})) == frozenset({"lidar"})
