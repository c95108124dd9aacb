"""mono3d: image-box geometry, the detector's output, the fitted defaults and a check on real frames."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from framework.errors import ConfigError, InputError
from framework.geometry.grid import GridSpec
from framework.kitti.calib import read_calibration
from framework.kitti.layout import default_root
from framework.types import Calibration, FrameInputs, SequenceInfo
from plugins.detectors.mono3d import calibrate, error_report, plugin
from plugins.detectors.mono3d.detector import (
    HALF_LENGTH_BOUNDS,
    Mono3D,
    Mono3DParams,
    ground_std,
    height_std,
    lateral_std,
    measure,
    score_to_probability,
)
from plugins.detectors.mono3d.geometry import (
    SOURCE_DISAGREE,
    SOURCE_FUSED,
    SOURCE_GROUND,
    SOURCE_HEIGHT,
    SOURCE_NONE,
    boxes_to_bev,
    fuse_ranges,
    height_bev,
    radial_covariance,
    truncation,
)
from plugins.detectors.mono3d.geometry_check import format_report, geometry_errors, geometry_report, object_frame_cars
from plugins.detectors.mono3d.matching import match_frame

ROOT = default_root()
OBJECT_ROOT = ROOT.parent / "kitti_object"
CALIB0 = read_calibration(ROOT / "training" / "calib" / "0000.txt")


def project(P2: np.ndarray, xyz_bev: np.ndarray) -> np.ndarray:
    """``(N, 2)`` pixels of BEV points (x forward, y left, z up → rect x = −y, y = −z, z = x)."""
    rect = np.column_stack([-xyz_bev[:, 1], -xyz_bev[:, 2], xyz_bev[:, 0], np.ones(len(xyz_bev))])
    uvw = rect @ P2.T
    return uvw[:, :2] / uvw[:, 2:3]


def boxes_with_bottom_at(P2: np.ndarray, ground_bev: np.ndarray, half_width_px: float = 40.0) -> np.ndarray:
    """Image boxes whose bottom-edge centre is the projection of each ground point."""
    uv = project(P2, ground_bev)
    return np.column_stack([uv[:, 0] - half_width_px, uv[:, 1] - 60, uv[:, 0] + half_width_px, uv[:, 1]])


def car_boxes(P2: np.ndarray, ground_bev: np.ndarray, height: float, half_width_px: float = 40.0) -> np.ndarray:
    """Image boxes standing on each ground point whose pixel height is f_y·height / depth (a car ``height`` tall)."""
    box = boxes_with_bottom_at(P2, ground_bev, half_width_px)
    box[:, 1] = box[:, 3] - P2[1, 1] * height / (ground_bev[:, 0] + P2[2, 3])
    return box


def fused_by_hand(p: Mono3DParams, r_ground: np.ndarray, r_height: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse-variance combination written out, both stds at the height range."""
    sg, sh = ground_std(r_height, p), height_std(r_height, p)
    w = sh**2 / (sg**2 + sh**2)
    return w * r_ground + (1 - w) * r_height, 1 / np.sqrt(1 / sg**2 + 1 / sh**2)


def info(sequence: int = 0, calibration: Calibration = CALIB0) -> SequenceInfo:
    return SequenceInfo(sequence, np.arange(5), calibration, np.eye(4)[None])


def inputs(frame: int, lidar: np.ndarray | None = None) -> FrameInputs:
    return FrameInputs(frame, np.eye(4), np.zeros((0, 4, 4)), lidar)


def write_rrc(folder: Path, sequence: int, rows: list[tuple]) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{sequence:04d}.txt").write_text("".join(",".join(f"{v:.6f}" for v in r) + "\n" for r in rows))
    return folder


# --- geometry -------------------------------------------------------------------------------------

def test_flat_ground_inverts_the_projection_and_offsets_along_the_line_of_sight() -> None:
    ground = np.array([[20.0, 3.0, -1.65], [8.0, -4.0, -1.65], [45.0, 10.0, -1.65]])
    box = boxes_with_bottom_at(CALIB0.P2, ground)
    m = boxes_to_bev(box, CALIB0.P2, 0.0)
    np.testing.assert_allclose(m.bottom, ground, atol=1e-9)
    np.testing.assert_allclose(m.xy, ground[:, :2], atol=1e-9)
    assert m.valid.all()
    pushed = boxes_to_bev(box, CALIB0.P2, np.array([1.5, 0.0, -1.0]))
    unit = ground[:, :2] / np.hypot(ground[:, 0], ground[:, 1])[:, None]
    np.testing.assert_allclose(pushed.xy, ground[:, :2] + np.array([1.5, 0.0, -1.0])[:, None] * unit, atol=1e-9)
    np.testing.assert_allclose(pushed.range - m.range, [1.5, 0.0, -1.0], atol=1e-9)


def test_sloped_tile_planes_are_followed() -> None:
    # Ground rising 5 % with x: z = -1.65 + 0.05 x, as unit-normal planes on every tile.
    spec = GridSpec()
    normal = np.array([-0.05, 0.0, 1.0]) / np.hypot(0.05, 1.0)
    planes = np.zeros((*spec.shape, 4))
    planes[..., :3] = normal
    planes[..., 3] = -1.65 * normal[2]
    ground = np.array([[30.0, 2.0, -0.15], [12.0, -5.0, -1.05], [25.0, 0.0, -0.4], [50.0, 0.0, 0.85]])
    box = boxes_with_bottom_at(CALIB0.P2, ground)
    m = boxes_to_bev(box, CALIB0.P2, 0.0, planes, spec)
    np.testing.assert_allclose(m.bottom[:3], ground[:3], atol=1e-6)
    flat = boxes_to_bev(box[:3], CALIB0.P2, 0.0)
    assert (flat.range > m.range[:3] + 1).all()  # flat ground puts a car on a rising road too far away
    # Known limit: a ground point above the camera is seen above the horizon, so it is dropped.
    assert m.valid.tolist() == [True, True, True, False]


def test_rays_at_or_above_the_horizon_are_invalid() -> None:
    cy = CALIB0.P2[1, 2]
    box = np.array([[600, cy - 40, 640, cy - 5], [600, cy - 40, 640, cy + 30]])
    m = boxes_to_bev(box, CALIB0.P2, 1.0)
    assert m.valid.tolist() == [False, True]
    assert np.isnan(m.xy[0]).all() and np.isfinite(m.xy[1]).all()


def test_radial_covariance_axes() -> None:
    bearing = np.array([0.0, np.pi / 2, 0.7])
    cov = radial_covariance(bearing, np.array([3.0, 2.0, 5.0]), 0.5)
    for k, phi in enumerate(bearing):
        e, n = np.array([np.cos(phi), np.sin(phi)]), np.array([-np.sin(phi), np.cos(phi)])
        np.testing.assert_allclose([e @ cov[k] @ e, n @ cov[k] @ n, e @ cov[k] @ n], [[9, 4, 25][k], 0.25, 0],
                                   atol=1e-12)


def test_truncation_flags_use_the_smallest_kitti_image() -> None:
    box = np.array([[100, 150, 200, 250], [100, 150, 200, 366], [2, 150, 200, 250], [1100, 150, 1220, 250],
                    [100, 3, 200, 250]])
    cut = truncation(box, (1242, 375), margin=6)
    assert cut.bottom.tolist() == [False, True, False, False, False]
    assert cut.side.tolist() == [False, False, True, True, False]  # 1220 >= 1224 - 6
    assert cut.top.tolist() == [False, False, False, False, True]


def test_height_range_inverts_the_pixel_height() -> None:
    # A car 1.5 m tall standing at depth 25 m spans f_y·1.5/25 rows; the near face is on the bottom-edge ray.
    ground = np.array([[25.0, 3.0, -1.65], [12.0, -4.0, -1.65], [50.0, 8.0, -1.65]])
    box = car_boxes(CALIB0.P2, ground, 1.5)
    m = height_bev(box, CALIB0.P2, 1.5, 0.0)
    np.testing.assert_allclose(m.bottom, ground, atol=1e-9)
    np.testing.assert_allclose(m.range, np.hypot(ground[:, 0], ground[:, 1]), atol=1e-9)
    np.testing.assert_allclose(m.bearing, boxes_to_bev(box, CALIB0.P2, 0.0).bearing, atol=1e-12)
    # Range scales with the assumed height; the offset adds along the line of sight.
    taller = height_bev(box, CALIB0.P2, 1.8, 2.0)
    np.testing.assert_allclose(taller.range - 2.0, 1.2 * m.range, rtol=2e-3)
    assert not height_bev(np.array([[10.0, 200, 50, 200]]), CALIB0.P2, 1.5).valid[0]  # no height


def test_fuse_ranges_weights_gates_and_falls_back() -> None:
    rg = np.array([20.0, 20.0, 40.0, 20.0, np.nan, 0.0])
    sg = np.array([1.0, 3.0, 1.0, 1.0, np.nan, 1.0])
    rh = np.array([22.0, 22.0, 22.0, np.nan, 30.0, np.nan])
    sh = np.array([1.0, 1.0, 1.0, np.nan, 2.0, np.nan])
    ok_g = np.array([True, True, True, True, False, False])
    ok_h = np.array([True, True, True, False, True, False])
    f = fuse_ranges(rg, sg, ok_g, rh, sh, ok_h, gate=3.0)
    np.testing.assert_allclose(f.range[:2], [21.0, (20 / 9 + 22) / (1 / 9 + 1)])
    np.testing.assert_allclose(f.std[:2], [np.sqrt(0.5), 1 / np.sqrt(1 / 9 + 1)])
    # 18 m apart at a combined sigma of 1.41 m: the height range alone, with its own std.
    assert f.range[2] == 22.0 and f.std[2] == 1.0 and abs(f.disagreement[2] - 18 / np.sqrt(2)) < 1e-12
    assert f.range[3] == 20.0 and f.range[4] == 30.0 and f.std[4] == 2.0 and np.isnan(f.range[5])
    assert f.source.tolist() == [SOURCE_FUSED, SOURCE_FUSED, SOURCE_DISAGREE, SOURCE_GROUND, SOURCE_HEIGHT,
                                 SOURCE_NONE]


def test_measure_fuses_and_keeps_boxes_above_the_horizon() -> None:
    p = Mono3DParams()
    ground = np.array([[15.0, 2.0, -1.65], [35.0, -3.0, -1.65]])
    box = car_boxes(CALIB0.P2, ground, p.car_height)
    m = measure(box, CALIB0, p)
    r_ground = boxes_to_bev(box, CALIB0.P2, p.centre_offset).range
    r_height = height_bev(box, CALIB0.P2, p.car_height, p.height_centre_offset).range
    expected, std = fused_by_hand(p, r_ground, r_height)
    np.testing.assert_allclose(m.range, expected, atol=1e-9)
    np.testing.assert_allclose(m.range_std, std, atol=1e-9)
    np.testing.assert_allclose(np.hypot(m.xy[:, 0], m.xy[:, 1]), expected, atol=1e-9)
    assert (m.source == SOURCE_FUSED).all()
    # Far away the height range dominates (its std grows as r, the ground's as r²).
    assert abs(m.range[1] - r_height[1]) < abs(m.range[1] - r_ground[1])
    for method, want in (("ground", r_ground), ("height", r_height)):
        np.testing.assert_allclose(measure(box, CALIB0, dataclasses.replace(p, range_method=method)).range, want)
    # A box whose bottom edge lies above the horizon (a climbing road) has only the height range.
    cy = CALIB0.P2[1, 2]
    high = measure(np.array([[600, cy - 40, 640, cy - 10]]), CALIB0, p)
    assert high.source[0] == SOURCE_HEIGHT and high.valid[0]
    np.testing.assert_allclose(high.range, height_bev(np.array([[600, cy - 40, 640, cy - 10]]), CALIB0.P2,
                                                      p.car_height, p.height_centre_offset).range)
    assert not measure(np.array([[600, cy - 40, 640, cy - 10]]), CALIB0,
                       dataclasses.replace(p, range_method="ground")).valid[0]


# --- detector -------------------------------------------------------------------------------------

def test_default_path_is_the_embedded_rrc_folder_and_output_contract() -> None:
    detector = Mono3D(Mono3DParams())
    assert detector.folder == ROOT / "detections" / "rrc_2d_car"
    assert detector.is_stand_in and "stand-in for MonoGRNet" in detector.provenance
    detector.start_sequence(info(0))
    det = detector.detect(inputs(114))  # 7 RRC boxes (scores 0.10-1.0), all inside the region
    n = len(det)
    assert n == 7 and det.sensor == "camera" and det.frame == 114
    assert det.extras["bbox2d"].shape == (n, 4)
    bev = det.boxes.bev
    assert ((bev[:, 0] > -3) & (bev[:, 0] < 57) & (np.abs(bev[:, 1]) < 48)).all()
    np.testing.assert_allclose(bev[:, 3:], np.tile([1.93, 0.82], (n, 1)))
    # Heading from the aspect ratio (tests/detectors/test_mono3d_heading.py): modulo pi, these cars
    # along the lane; the std at least the floor, the box cut at the image's left edge the prior's.
    assert (np.abs(bev[:, 2]) < 0.05).all()
    std = np.sqrt(det.covariance[:, 2, 2])
    cut = det.extras["bbox2d"][:, 0] < 6
    assert cut.sum() == 1 and std[cut][0] > 0.5 and (std[~cut] >= 0.3).all() and (std[~cut] < 0.4).all()
    np.testing.assert_allclose(det.boxes.z, -1.65 + 0.76)
    assert ((det.probability > 0.03) & (det.probability <= 0.99)).all()
    cov = det.covariance
    np.testing.assert_allclose(cov, np.swapaxes(cov, 1, 2))
    assert (np.linalg.eigvalsh(cov) > 0).all()
    np.testing.assert_allclose(cov[:, 3:, 3:], np.broadcast_to(np.diag([0.2**2, 0.053**2]), (n, 2, 2)))
    assert not cov[:, 2, [0, 1, 3, 4]].any()
    old = Mono3D(Mono3DParams(heading_method="constant"))
    old.start_sequence(info(0))
    constant = old.detect(inputs(114))
    np.testing.assert_allclose(constant.boxes.bev[:, [0, 1, 3, 4]], bev[:, [0, 1, 3, 4]])
    assert not constant.boxes.bev[:, 2].any()
    np.testing.assert_allclose(constant.covariance[:, 2, 2], 0.3927**2)
    assert not cov[:, :2, 2:].any()
    # Radial: the largest x-y axis points along the line of sight.
    _, v = np.linalg.eigh(cov[:, :2, :2])
    los = bev[:, :2] / np.hypot(bev[:, 0], bev[:, 1])[:, None]
    np.testing.assert_allclose(np.abs(np.einsum("ij,ij->i", v[:, :, 1], los)), 1.0, atol=1e-9)
    assert len(detector.detect(inputs(100_000))) == 0  # beyond the file: no detections


def test_filters_cut_boxes_and_noise(tmp_path: Path) -> None:
    p = Mono3DParams()
    ground = np.array([[20.0, 3.0, -1.65], [80.0, 0.0, -1.65], [30.0, -2.0, -1.65], [30.0, 1.0, -1.65]])
    box = car_boxes(CALIB0.P2, ground, p.car_height)
    cy = CALIB0.P2[1, 2]
    rows = [(0, *box[0], 0.9), (0, *box[1], 0.9), (0, *box[2], 0.0), (0, *box[3], 0.8),
            (0, 600, cy - 40, 640, cy - 10, 0.9),  # bottom above the horizon: height range only
            (0, 600, cy - 40, 640, cy - 40, 0.9),  # above the horizon and no height: no range at all
            (1, 300, 200, 500, 373, 0.95)]  # cut by the image bottom
    folder = write_rrc(tmp_path / "rrc", 7, rows)
    p = dataclasses.replace(p, path=str(folder))
    detector = Mono3D(p)
    detector.start_sequence(info(7))
    det = detector.detect(inputs(0))
    # Kept: rows 0, 3, 4. Row 1 is beyond x = 57 m, row 2 has p = 0.001 <= 0.03, row 5 has no range.
    np.testing.assert_allclose(det.score, [0.9, 0.8, 0.9])
    np.testing.assert_allclose(det.extras["bbox2d"], np.array([r[1:5] for r in rows])[[0, 3, 4]])
    kept = box[[0, 3]]
    r, along = fused_by_hand(p, boxes_to_bev(kept, CALIB0.P2, p.centre_offset).range,
                             height_bev(kept, CALIB0.P2, p.car_height, p.height_centre_offset).range)
    high = height_bev(np.array([rows[4][1:5]]), CALIB0.P2, p.car_height, p.height_centre_offset)
    r = np.append(r, high.range)
    along = np.append(along, height_std(high.range, p))
    np.testing.assert_allclose(np.hypot(det.boxes.bev[:, 0], det.boxes.bev[:, 1]), r, atol=1e-9)
    across = lateral_std(r, np.zeros(3, bool), p)
    np.testing.assert_allclose(np.linalg.eigvalsh(det.covariance[:, :2, :2]), np.column_stack([across, along]) ** 2)
    # The height-only box stands where its bottom-edge ray is at that depth (here above the camera).
    assert det.boxes.z[2] > 0 and np.isfinite(det.boxes.z).all()
    cut = detector.detect(inputs(1))
    assert len(cut) == 1
    np.testing.assert_allclose(np.sort(np.linalg.eigvalsh(cut.covariance[0, :2, :2])),
                               [p.truncated_lateral_std**2, p.truncated_range_std**2])
    plain = boxes_to_bev(np.array([[300, 200, 500, 373]]), CALIB0.P2, p.truncated_centre_offset)
    np.testing.assert_allclose(cut.boxes.bev[0, :2], plain.xy[0])


def test_probability_mapping_is_monotone_and_capped() -> None:
    p = Mono3DParams()
    s = np.linspace(0, 1, 1001)
    prob = score_to_probability(s, p)
    assert (np.diff(prob) >= 0).all() and prob[-1] == 0.99 and prob[0] < 0.03
    # The RRC files start at score 0.1: those still pass the 0.03 cut (p about 0.53).
    assert 0.45 < score_to_probability(np.array([0.1]), p)[0] < 0.6


def test_lidar_ground_on_a_real_frame(tmp_path: Path) -> None:
    # Object frame 000002: one labelled Car at 34.4 m on a road that falls away (label bottom at z = -2.34).
    (car,) = [f for f in object_frame_cars(OBJECT_ROOT, [2])]
    folder = write_rrc(tmp_path / "rrc", 0, [(0, *car["bbox2d"][0], 0.99)])
    truth = car["xy"][0]

    def error(ground: str, lidar: np.ndarray | None, method: str) -> float:
        detector = Mono3D(Mono3DParams(path=str(folder), ground=ground, range_method=method))
        detector.start_sequence(info(0, car["calibration"]))
        return float(np.hypot(*(detector.detect(inputs(0, lidar)).boxes.bev[0, :2] - truth)))

    # The ground range alone: the lidar planes follow the falling road, flat ground does not.
    assert error("lidar", car["lidar"], "ground") < 1.0 < 5.0 < error("flat", car["lidar"], "ground")
    assert error("auto", car["lidar"], "ground") == error("lidar", car["lidar"], "ground")
    assert error("auto", None, "ground") == error("flat", car["lidar"], "ground")
    # Fused: the height range carries this car with either ground (measured 0.1 m flat, 0.6 m lidar).
    assert error("flat", None, "fused") < 1.0 and error("lidar", car["lidar"], "fused") < 1.0
    detector = Mono3D(Mono3DParams(path=str(folder), ground="lidar"))
    detector.start_sequence(info(0, car["calibration"]))
    with pytest.raises(ConfigError, match="ground=lidar needs lidar"):
        detector.detect(inputs(0))


def test_bad_inputs_and_params(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="2-D detection folder not found"):
        Mono3D(Mono3DParams(path=str(tmp_path / "nowhere"))).start_sequence(info(0))
    folder = tmp_path / "rrc"
    folder.mkdir()
    (folder / "0000.txt").write_text("0,10,20,30,40,0.5\n0,30,20,10,40,0.5\n")
    with pytest.raises(InputError, match=r"0000.txt:2: expected an image box with x2 >= x1"):
        Mono3D(Mono3DParams(path=str(folder))).start_sequence(info(0))
    (folder / "0000.txt").write_text("0,10,20,30,40,1.5\n")
    with pytest.raises(InputError, match=r"0000.txt:1: expected a score in \[0.0, 1.0\]"):
        Mono3D(Mono3DParams(path=str(folder))).start_sequence(info(0))
    with pytest.raises(InputError, match=r"0004.txt: file not found"):
        Mono3D(Mono3DParams(path=str(folder))).start_sequence(info(4))
    with pytest.raises(ConfigError, match="ground must be one of flat, lidar, auto"):
        Mono3D(Mono3DParams(ground="stereo"))
    with pytest.raises(ConfigError, match="lateral_std"):
        Mono3D(Mono3DParams(lateral_std=0.0))
    with pytest.raises(ConfigError, match="range_method must be one of fused, ground, height"):
        Mono3D(Mono3DParams(range_method="stereo"))
    with pytest.raises(ConfigError, match="car_height"):
        Mono3D(Mono3DParams(car_height=0.0))
    with pytest.raises(ConfigError, match="height_std_floor, height_std_ratio, height_std_quadratic are all 0"):
        Mono3D(Mono3DParams(height_std_floor=0.0, height_std_ratio=0.0, height_std_quadratic=0.0))
    with pytest.raises(ConfigError, match="no calibration"):
        Mono3D(Mono3DParams()).detect(inputs(0))
    assert Mono3D(Mono3DParams(half_length=3.0)).half_length == HALF_LENGTH_BOUNDS[1]


def test_plugin_hook_builds_the_detector() -> None:
    (spec,) = plugin.persistbench_detectors()
    assert spec.name == "mono3d" and spec.params is Mono3DParams and "STAND-IN" in spec.summary
    assert isinstance(spec.build({"name": "mono3d", "ground": "flat"}), Mono3D)


# --- geometry check on the six real KITTI object frames ------------------------------------------

def test_geometry_on_real_object_frames() -> None:
    """Labelled Cars of the embedded object frames, their own label_2 boxes as input.

    Measured (shipped params): 5 Cars at 13-61 m. Ground range alone, flat ground: errors -1.6,
    -9.9, -10.3, -14.1, -18.9 m (relative -0.12 .. -0.31): these roads fall away from the car
    (label bottoms at z = -1.75 .. -2.39 instead of -1.65), so a flat ground places every car too
    near. Lidar ground planes fitted to each frame's sweep (the authors' fit, issue 15: ties keep the
    level starting plane, so gentle slopes stay level): -0.7, -0.9, -5.8, -8.3 m (relative <= 0.16,
    median 0.10) for the four cars inside the 57 m grid (our earlier, finer fit: -0.7, -0.9, -1.8,
    -6.8); the 61 m car lies beyond it (extrapolated edge plane, -20 m).
    Height range alone: -0.2, +0.7, -0.4, +3.9, -6.0 m (relative -0.10 ..
    +0.07), no ground involved. Fused (flat): -0.6, +0.1, -0.8, +3.4, -6.4 m (relative -0.11 ..
    +0.06, median -0.02). Bearing errors are all below 0.25 deg. Bounds below leave a small margin.
    """
    frames = object_frame_cars(OBJECT_ROOT)
    ground_only = Mono3DParams(range_method="ground")
    flat = geometry_errors(frames, ground_only, ground="flat")
    lidar = geometry_errors(frames, ground_only, ground="lidar")
    height = geometry_errors(frames, Mono3DParams(range_method="height"))
    fused = geometry_errors(frames)
    assert len(flat["range"]) == 5 and flat["valid"].all() and not flat["bottom_cut"].any()
    rel_flat = flat["range_error"] / flat["range"]
    assert ((rel_flat < -0.08) & (rel_flat > -0.35)).all()
    inside = np.concatenate([f["xy"][:, 0] for f in frames]) < 57
    rel_lidar = lidar["range_error"][inside] / lidar["range"][inside]
    assert inside.sum() == 4 and (np.abs(rel_lidar) < 0.18).all() and np.median(np.abs(rel_lidar)) < 0.12
    assert np.median(np.abs(rel_lidar)) < np.median(np.abs(rel_flat[inside])) / 2
    rel_height = height["range_error"] / height["range"]
    rel_fused = fused["range_error"] / fused["range"]
    assert (height["source"] == SOURCE_HEIGHT).all() and (fused["source"] == SOURCE_FUSED).all()
    for rel in (rel_height, rel_fused):
        assert (np.abs(rel) < 0.12).all() and np.median(np.abs(rel)) < 0.06
        assert np.median(np.abs(rel)) < np.median(np.abs(rel_flat)) / 4
    # The fused std covers the fused error on these cars (|z| < 2).
    assert (np.abs(fused["range_error"]) < 2 * fused["range_std"]).all()
    for err in (flat, lidar, fused):
        assert np.degrees(np.abs(err["bearing_error"])).max() < 0.3


def test_geometry_report_table() -> None:
    rows = geometry_report(OBJECT_ROOT)
    assert set(rows[0]) == {"range_lo", "range_hi", "n", "median_range_error", "median_relative_error",
                            "median_ground_relative_error", "median_height_relative_error",
                            "median_abs_bearing_error"}
    assert sum(r["n"] for r in rows[:-1]) == rows[-1]["n"] == 5
    assert rows[-1]["median_ground_relative_error"] < -0.2  # flat ground on falling roads (see the test above)
    assert abs(rows[-1]["median_relative_error"]) < 0.05 and abs(rows[-1]["median_height_relative_error"]) < 0.05
    # lidar planes (the authors' fit) halve the flat-ground bias: median -0.14 against -0.26 (see the test above)
    assert geometry_report(OBJECT_ROOT, ground="lidar")[-1]["median_ground_relative_error"] > -0.16
    old = geometry_report(OBJECT_ROOT, Mono3DParams(range_method="ground"))[-1]
    assert old["median_relative_error"] == old["median_ground_relative_error"] < -0.2
    assert np.isnan(old["median_height_relative_error"])
    text = format_report(rows)
    assert text.count("\n") == len(rows) + 1 and "| all | 5 |" in text


# --- calibration -----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def fit() -> dict[str, float]:
    return calibrate.fit_all()


def test_shipped_defaults_are_the_fitted_values(fit: dict[str, float]) -> None:
    """Refit on scenes 10-20 (about 4 s): every shipped constant within 0.01 + 1 % of the fit (rounding)."""
    shipped = dataclasses.asdict(Mono3DParams())
    off = {k: (fit[k], shipped[k]) for k in calibrate.FITTED if abs(fit[k] - shipped[k]) > 0.01 + 0.01 * abs(fit[k])}
    assert not off, f"Mono3DParams defaults differ from calibrate.fit_all(): {off}"


def test_fit_quality(fit: dict[str, float]) -> None:
    # The score carries information: leave-one-sequence-out log loss well below the base rate's.
    assert fit["loso_log_loss_logit"] < 0.7 * fit["loso_log_loss_constant"]
    assert fit["probability_slope"] > 0  # monotone increasing
    # The trimmed fits keep almost everything (gross outliers only: slopes far away, hidden bottoms).
    assert fit["height_inlier_fraction"] > 0.94 and fit["along_inlier_fraction"] > 0.93
    assert fit["across_inlier_fraction"] > 0.95
    # The effective car height is a car's (KITTI cars are about 1.5 m tall), the centre beyond the near face.
    assert 1.4 < fit["car_height"] < 1.6 and 1.5 < fit["height_centre_offset"] < 3.5
    # Camera geometry: the bearing is much better than either range; the height range is the
    # better one beyond ~12 m, the ground range only near.
    p = Mono3DParams()
    r = np.array([10.0, 30.0])
    assert (height_std(r, p) > 3 * lateral_std(r, np.zeros(2, bool), p)).all()
    assert ground_std(np.array([8.0]), p)[0] < height_std(np.array([8.0]), p)[0]
    far = np.array([15.0, 30.0, 50.0])
    assert (height_std(far, p) < ground_std(far, p)).all()


@pytest.fixture(scope="module")
def fit_table() -> dict:
    return error_report.range_error_table(calibrate.FIT_SEQUENCES)


def test_fused_range_beats_the_ground_range_on_the_fit_scenes(fit_table: dict) -> None:
    """Along-track error on scenes 10-20 by label range (the fit data; scenes 0-9 only in the report).

    Measured: ground-only robust sd 0.34, 1.08, 4.15, 12.2, 19.0, 27.1 m and fused 0.38, 0.76,
    1.32, 2.42, 2.92, 4.29 m in the bins 0-10, 10-20, ..., 50-80 m; the fused model sd (the std
    the detector reports) is 0.86-1.08 times the robust sd from 10 m on; 793 boxes decided by the
    gate, the height range the closer one in 82 % of them.
    """
    rows = fit_table["rows"]
    assert [r["lo"] for r in rows] == list(error_report.TABLE_BINS[:-1]) and fit_table["n_rows"] > 11000
    for r in rows[1:]:
        assert r["fused_sd"] < r["ground_sd"] and abs(r["fused_median"]) < 1.0
        assert 0.8 < r["fused_model_sd"] / r["fused_sd"] < 1.25
    for r in rows[2:]:
        assert r["fused_sd"] < 0.4 * r["ground_sd"] and r["fused_within_2m"] > r["ground_within_2m"] + 0.3
    n_gate, height_closer = fit_table["disagree"]
    assert n_gate > 500 and height_closer > 0.75  # the documented reason for the gate's choice
    assert "| 20-30 |" in error_report.format_range_table(fit_table)


def test_calibration_refuses_the_evaluated_scenes() -> None:
    with pytest.raises(ValueError, match="must not use the evaluated scenes"):
        calibrate.fit_all(data=calibrate.collect(sequences=[3]))


def test_matching_is_one_to_one_by_score() -> None:
    from framework.kitti.labels import read_tracking_labels

    gt = read_tracking_labels(ROOT / "training" / "label_02" / "0000.txt")[0]
    car = int(np.flatnonzero(gt.category <= 1)[0])
    box = np.vstack([gt.bbox2d[car] + 1.0, gt.bbox2d[car], [0, 0, 5, 5]])
    match, ignored = match_frame(box, np.array([0.5, 0.9, 0.7]), gt)
    assert match.tolist() == [-1, car, -1]  # the higher score takes the car; the duplicate is false
    assert not ignored.any()
