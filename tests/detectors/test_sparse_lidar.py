"""sparse_lidar detector (SPEC §5.2): synthetic single-laser scans, the output contract, the real frames.

The synthetic scans are cast in 2-D the way one laser of the HDL-64E sees a scene: rays every
0.0031 rad from the velodyne origin, each return at the nearest of a box car, optional walls and
the flat road where the beam meets it.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from framework.api import DetectorSpec
from framework.errors import ConfigError
from framework.geometry.grid import GridSpec
from framework.ground_truth import CAR
from framework.kitti.calib import read_calibration
from framework.lidar.ground import flat_ground
from framework.lidar.simulator import simulate_object_frame
from framework.types import FrameInputs
from plugins.detectors.sparse_lidar import plugin
from plugins.detectors.sparse_lidar.detector import (
    FRAGMENT_UNOBSERVED_VARIANCE,
    SparseLidar,
    SparseLidarParams,
)
from plugins.detectors.sparse_lidar.measurement import interval_gaussian
from plugins.detectors.sparse_lidar.rectangle import fit_rectangle
from plugins.detectors.sparse_lidar.segment import segment_ring
from plugins.detectors.voxeljones.table import real_object_frames

ROOT = Path(__file__).resolve().parents[2]
OBJECT_ROOT = ROOT / "data" / "kitti_object"
CALIB = ROOT / "data" / "kitti" / "training" / "calib" / "0000.txt"
STEP = 0.0031  # HDL-64E azimuth step [rad]
ROAD = -1.65  # flat road in the BEV frame


@pytest.fixture(scope="module")
def detector() -> SparseLidar:
    det = SparseLidar(SparseLidarParams())
    det.set_calibration(read_calibration(CALIB))
    return det


@pytest.fixture(scope="module")
def planes() -> np.ndarray:
    return flat_ground(GridSpec())


def _box_hit(origin: np.ndarray, u: np.ndarray, box: tuple[float, float, float, float, float]) -> float:
    """Distance along unit ray ``u`` from ``origin`` to an oriented 2-D box (inf if missed); slab test."""
    x, y, h, hl, hw = box
    c, s = math.cos(h), math.sin(h)
    rel = origin - np.array([x, y])
    o = np.array([c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1]])
    d = np.array([c * u[0] + s * u[1], -s * u[0] + c * u[1]])
    t_near, t_far = -math.inf, math.inf
    for k, half in enumerate((hl, hw)):
        if abs(d[k]) < 1e-12:
            if abs(o[k]) > half:
                return math.inf
            continue
        t1, t2 = sorted(((-half - o[k]) / d[k], (half - o[k]) / d[k]))
        t_near, t_far = max(t_near, t1), min(t_far, t2)
    return t_near if t_near <= t_far and t_near > 0 else math.inf


def scan(detector: SparseLidar, elevation_deg: float, boxes: list[tuple[float, float, float, float, float]],
         half_fov: float = 0.8) -> np.ndarray:
    """``(m, 3)`` BEV returns of one laser at ``elevation_deg`` over a flat road with the given boxes."""
    sensor = detector._sensor
    tan_e = math.tan(math.radians(elevation_deg))
    road_hit = (ROAD - sensor[2]) / tan_e if tan_e < 0 else math.inf
    out = []
    for phi in np.arange(-half_fov, half_fov, STEP):
        u = np.array([math.cos(phi), math.sin(phi)])
        t = min([road_hit, *(_box_hit(sensor[:2], u, b) for b in boxes)])
        if math.isfinite(t) and t < 120:
            z = ROAD if t == road_hit else sensor[2] + t * tan_e
            out.append([sensor[0] + t * u[0], sensor[1] + t * u[1], z])
    return np.array(out)


def _heading_error(a: float, b: float) -> float:
    """|a − b| modulo π (a box heading is an axis)."""
    return abs((a - b + math.pi / 2) % math.pi - math.pi / 2)


@pytest.mark.parametrize("car", [(15.0, 3.0, 0.5, 1.6, 0.75),  # L view of a small car: size from the bounds
                                 (15.0, 0.0, 0.0, 2.2, 0.9)],  # rear only: length from the mold prior
                         ids=["L-view", "rear-only"])
def test_box_car_gives_one_accurate_box(detector: SparseLidar, planes: np.ndarray,
                                        car: tuple[float, float, float, float, float]) -> None:
    points = scan(detector, -3.0, [car])  # beam ~0.95 m above the road at the car
    batch = detector.detect_ring(points, planes, 16)
    boxes = ~batch.extras["fragment"]
    assert boxes.sum() == 1, batch.boxes.bev
    bev = batch.boxes.bev[boxes][0]
    assert math.hypot(bev[0] - car[0], bev[1] - car[1]) < 0.3
    assert _heading_error(bev[2], car[2]) < 0.1
    assert abs(bev[3] - car[3]) < 0.3 and abs(bev[4] - car[4]) < 0.3
    cov = batch.covariance[boxes][0]
    assert np.allclose(cov, cov.T) and np.linalg.eigvalsh(cov).min() > 0
    assert batch.boxes.z[boxes][0] == pytest.approx(ROAD + 0.85)
    assert batch.sensor == "laser16" and batch.probability[0] == 0.5


def test_flat_ground_ring_gives_nothing(detector: SparseLidar, planes: np.ndarray) -> None:
    points = scan(detector, -5.0, [])  # meets the road ~20 m out, all around
    # lose 10 of every 50 returns (dark patches): the arc breaks into car-sized 2.4 m pieces, so only
    # the ground test keeps them from becoming boxes or fragments
    points = points[np.arange(len(points)) % 50 >= 10]
    assert len(points) > 400
    batch = detector.detect_ring(points, planes, 21)
    assert len(batch) == 0 and batch.extras["fragment"].shape == (0,)
    lifted = points + np.array([0.0, 0.0, 0.5])  # the same pieces 0.5 m up (a kerb-high wall) are not ground
    assert len(detector.detect_ring(lifted, planes, 21)) >= 8  # ~10 pieces


def test_short_wall_gives_a_fragment(detector: SparseLidar, planes: np.ndarray) -> None:
    wall = (15.0, -2.0, 0.0, 0.05, 0.4)  # 0.8 m across the beams, 10 cm deep: too short for a box
    batch = detector.detect_ring(scan(detector, -3.0, [wall]), planes, 16)
    assert len(batch) == 1 and batch.extras["fragment"].tolist() == [True]
    bev, cov = batch.boxes.bev[0], batch.covariance[0]
    assert math.hypot(bev[0] - 14.95, bev[1] + 2.0) < 0.1  # centre of the seen face
    assert bev[2:].tolist() == [0.0, 2.0, 0.9]
    assert np.count_nonzero(cov - np.diag(np.diag(cov))) == 0
    assert cov[0, 0] == cov[1, 1] >= 0.3**2
    assert (np.diag(cov)[2:] == FRAGMENT_UNOBSERVED_VARIANCE).all()


def test_wall_behind_car_does_not_merge_and_bounds(detector: SparseLidar, planes: np.ndarray) -> None:
    """A 16 m wall across the line of sight, ~2 m behind the car: separate segments; one good car box."""
    car = (15.0, 3.0, 0.5, 2.2, 0.9)
    phi = math.atan2(car[1], car[0])
    wall = (19.5 * math.cos(phi), 19.5 * math.sin(phi), phi, 0.1, 8.0)
    batch = detector.detect_ring(scan(detector, -3.0, [car, wall]), planes, 16)
    bev = batch.boxes.bev[~batch.extras["fragment"]]
    near = bev[np.hypot(bev[:, 0] - car[0], bev[:, 1] - car[1]) < 0.3]
    assert len(near) == 1 and _heading_error(near[0, 2], car[2]) < 0.1


def test_segmentation_skips_outliers_and_splits_concave_runs() -> None:
    # a straight run 0.1 m apart with one spurious return 1 m behind it: one segment, outlier excluded
    run = np.column_stack([np.full(20, 10.0), np.linspace(-1.0, 1.0, 20)])
    run[7, 0] = 11.0
    member, first, last = segment_ring(run, 0.4, 3, 1.0)
    assert len(first) == 1 and member[7] == -1 and (np.delete(member, 7) == 0).all()
    # two walls meeting in an inward corner 3 m behind the chord (a V opening to the sensor): split there
    t = np.linspace(0.0, 1.0, 34)[:, None]
    vee = np.vstack([(1 - t) * [10.0, -2.0] + t * [13.0, -0.5], (1 - t[1:]) * [13.0, -0.5] + t[1:] * [10.0, 1.0]])
    member, first, last = segment_ring(vee, 0.4, 3, 1.0)
    assert len(first) == 2 and last[0] + 1 == first[1] == 33  # the corner return starts the second part
    # the same V only 0.5 m deep stays whole
    shallow = vee.copy()
    shallow[:, 0] = 10.0 + (shallow[:, 0] - 10.0) / 6
    assert len(segment_ring(shallow, 0.4, 3, 1.0)[1]) == 1


def test_rectangle_fit_recovers_an_l_shape() -> None:
    corner, h = np.array([12.0, 1.0]), 0.3
    e1, e2 = np.array([math.cos(h), math.sin(h)]), np.array([-math.sin(h), math.cos(h)])
    pts = np.vstack([corner + np.outer(np.linspace(0, 4.0, 30), e1), corner + np.outer(np.linspace(0, 1.8, 12), e2)])
    pts = pts[np.argsort(np.arctan2(pts[:, 1], pts[:, 0]))]
    theta, a_lo, a_hi, b_lo, b_hi = fit_rectangle(pts[:, 0].copy(), pts[:, 1].copy(), 0.05)
    assert (theta - h) % (math.pi / 2) < 0.03 or (h - theta) % (math.pi / 2) < 0.03
    assert sorted([a_hi - a_lo, b_hi - b_lo]) == pytest.approx([1.8, 4.0], abs=0.1)


def test_interval_gaussian_uniform_variances_and_mold() -> None:
    # pinned low side, high side uniform on [4, 6], no prior information (very wide mold)
    mid, half, cov = interval_gaussian(0.0, 0.0, 4.0, 6.0, -1e3, 1e3, 0.0)
    assert mid == pytest.approx(2.5) and half == pytest.approx(2.5)
    assert cov[1, 1] == pytest.approx(4 / 12 / 4, rel=1e-3)  # var(hi)/4
    # unbounded high side: the mold decides the size
    mid, half, _ = interval_gaussian(0.0, 0.0, 0.05, 12.05, 1.475, 2.94, 0.0025)
    assert half == pytest.approx((1.475 + 2.94) / 2, abs=0.05)


def test_missing_lidar_or_calibration_raises_config_error() -> None:
    det = SparseLidar(SparseLidarParams())
    inputs = FrameInputs(0, np.eye(4), np.zeros((0, 4, 4)), None)
    with pytest.raises(ConfigError, match=r"^detector sparse_lidar needs lidar: set dataset\.lidar=real or simulated$"):
        det.detect(inputs)
    with pytest.raises(ConfigError, match="no calibration"):
        det.detect(FrameInputs(0, np.eye(4), np.zeros((0, 4, 4)), np.zeros((10, 4), np.float32)))
    with pytest.raises(ConfigError, match=r"detector\.rings"):
        SparseLidar(SparseLidarParams(rings=[1, 64]))


def test_plugin_spec() -> None:
    (spec,) = plugin.persistbench_detectors()
    assert isinstance(spec, DetectorSpec) and spec.name == "sparse_lidar"
    assert spec.requires(spec.make_params({})) == frozenset({"lidar"})
    det = spec.build({"segment_gap": 0.45})
    assert isinstance(det, SparseLidar) and det.params.segment_gap == 0.45
    assert det.provenance == "6-laser segmentation (rings 1, 6, 11, 16, 21, 26) of the lidar sweep"


@pytest.fixture(scope="module")
def real_frames() -> list:
    frames = real_object_frames(OBJECT_ROOT)
    assert len(frames) == 6
    return frames


def test_output_contract_on_a_real_frame(real_frames: list) -> None:
    _, inputs, calibration = real_frames[3]
    det = SparseLidar(SparseLidarParams())
    det.set_calibration(calibration)
    batches = det.detect(inputs)
    assert [b.sensor for b in batches] == ["laser1", "laser6", "laser11", "laser16", "laser21", "laser26"]
    assert sum(len(b) for b in batches) > 0
    for b in batches:
        frag = b.extras["fragment"]
        assert set(b.extras) == {"fragment"} and frag.dtype == bool and frag.shape == (len(b),)
        assert b.frame == inputs.frame and b.boxes.has_height
        assert (b.score == 0.5).all() and (b.probability == 0.5).all()
        assert np.allclose(b.covariance, np.transpose(b.covariance, (0, 2, 1)))
        assert (np.linalg.eigvalsh(b.covariance) > 0).all()
        assert (np.abs(b.boxes.bev[~frag, 2]) <= math.pi / 2).all()
        assert (b.boxes.bev[frag, 2:] == [0.0, 2.0, 0.9]).all()
    order = [3, 1]  # a different ring order is kept
    det2 = SparseLidar(SparseLidarParams(rings=order))
    det2.set_calibration(calibration)
    assert [b.sensor for b in det2.detect(inputs)] == ["laser3", "laser1"]


def _near(batches: list, xy: np.ndarray, radius: float) -> tuple[bool, bool]:
    """(a box within ``radius`` of ``xy``, any row within it) over all batches."""
    box = any_row = False
    for b in batches:
        d = np.hypot(b.boxes.bev[:, 0] - xy[0], b.boxes.bev[:, 1] - xy[1]) < radius
        box |= bool((d & ~b.extras["fragment"]).any())
        any_row |= bool(d.any())
    return box, any_row


def test_real_object_frames_recall_and_clutter(real_frames: list) -> None:
    """Labelled cars within 40 m of the camera on the six embedded real frames, and clutter per frame.

    Measured (defaults): 2 such cars (frame 2 at 34.5 m, frame 3 at 13.3 m; frame 4's nearer car is
    at 41.4 m); found by a box within 2 m: 1, by a box or fragment: 1 (frame 3, a ring-26 box 0.4 m
    from the label). The 34.5 m car is missed for reasons SPEC §5.2 accepts: ring 16 hits its
    bumper 0.10–0.16 m above the fitted ground (a supertile fit ~0.2 m high there), so the segment
    is "ground"; ring 11 gets 3 + 4 returns through its rear window, too short for a fragment.
    Floor: 1 of 2. With two cars no floor below the measurement can fail; this one fails if the
    close, unoccluded car is lost, which every working version of the detector finds (it is the
    paper's easy case). Rows farther than 2 m from every labelled object: 58.5 per frame
    (mostly fragments on walls, poles and vegetation; the paper: "also detects many irrelevant
    objects"); the band 5–150 catches a detector that stops segmenting or stops rejecting ground.
    """
    cars = found_box = found_any = 0
    clutter = []
    for gt, inputs, calibration in real_frames:
        det = SparseLidar(SparseLidarParams())
        det.set_calibration(calibration)
        batches = det.detect(inputs)
        labelled = gt.boxes.bev[gt.category != 8]  # everything but DontCare
        rows = np.concatenate([b.boxes.bev for b in batches])
        far = np.hypot(rows[:, None, 0] - labelled[None, :, 0], rows[:, None, 1] - labelled[None, :, 1]).min(1) > 2
        clutter.append(int(far.sum()))
        for car in gt.boxes.bev[gt.category == CAR]:
            if math.hypot(car[0], car[1]) < 40:
                cars += 1
                box, any_row = _near(batches, car, 2.0)
                found_box += box
                found_any += any_row
    assert cars == 2
    assert found_any >= 1 and found_box >= 1
    assert 5 <= np.mean(clutter) <= 150


def test_simulated_sweep_finds_the_car(real_frames: list) -> None:
    """Simulated lidar (clockwise file order, ±71° window) of object frame 3: the 13 m car gets a good box."""
    gt, _, calibration = real_frames[3]
    det = SparseLidar(SparseLidarParams())
    det.set_calibration(calibration)
    sweep = simulate_object_frame(OBJECT_ROOT, 3)
    batches = det.detect(FrameInputs(3, np.eye(4), np.zeros((0, 4, 4)), sweep, True))
    car = gt.boxes.bev[gt.category == CAR][0]
    best = min((math.hypot(*(b.boxes.bev[i, :2] - car[:2])), _heading_error(b.boxes.bev[i, 2], car[2]))
               for b in batches for i in np.flatnonzero(~b.extras["fragment"]))
    assert best[0] < 0.3 and best[1] < 0.1
