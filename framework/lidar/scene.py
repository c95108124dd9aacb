"""Per-frame lidar scenes: ground, labelled objects and seeded static clutter, in the velodyne frame.

Why this shape: the ray caster (:mod:`framework.lidar.raycast`) wants one flat float64 table of
primitives per frame. Labelled objects move, so they are rebuilt each frame from the labels; the
static world (buildings, walls, poles, trees, hedges, parked containers) is generated ONCE per
drive in world coordinates along the driven trajectory and only re-expressed in each frame's
velodyne frame. That is what makes the clutter *persistent*: the same pole is seen from every frame
at the same world position, exactly the kind of object that produces the persistent false
detections the paper is about.

Issue 14 added what the tracking check of ``mode=lidar_check`` found missing (upper lasers seeing
too far, too few and too clean false segments, too many returns on cars): a *kerb band* of garden
fences and hedges right behind the pavement, houses behind the tree rows and open stretches,
clumps of shrubs, foliage as volumes in which beams stop at a random depth (:mod:`.raycast`), a
return dropout on car bodies, and the 80 m range cut of the real sweeps. Road-side rows keep their
coverage round bends (:func:`build_static_world`). Their constants are :class:`SceneParams` fields,
tuned on the tuning frames only (frames 0–76 of sequence 0000, the object frames).

Frames. World = the frame-0 IMU frame (``pose_i`` is the IMU pose of frame i in it, KITTI devkit);
velodyne ← IMU is ``Tr_imu_to_velo``; labels are BEV boxes (camera origin, :mod:`framework.types`)
turned into velodyne coordinates with ``inv(velo_to_rect) · inv(RECT_TO_BEV)``. A KITTI object frame
has no poses: its world is its own velodyne frame and the drive is taken to be straight ahead.

Every random choice comes from ``numpy.random.default_rng((seed, sequence, purpose))``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from framework.lidar.raycast import ABSORBER, BOX, CYLINDER, GROUND_COLUMNS, PRIM_COLUMNS
from framework.lidar.sensor import SensorParams
from framework.types import CATEGORY_CODES, RECT_TO_BEV, Boxes, Calibration

DONTCARE_CODE = CATEGORY_CODES["DontCare"]

FloatArray = NDArray[np.float64]

#: Primitive groups (last column): labelled object, static clutter, the recording car.
LABELLED, CLUTTER, EGO = 0, 1, 2

#: Car paint classes (reflectivity, probability). Dark paint returns far fewer points: with the
#: detection model of :mod:`framework.lidar.raycast` a ρ = 0.08 car loses most returns beyond ~40 m.
#: Clutter segment kinds along each road side: building, wall/fence, tree row, hedge, open.
#: Tuned against the points in the upper rings (0–23): about 85 % of the real beams above the
#: horizon return, so open stretches are rare.
KIND_PROBABILITIES = (0.45, 0.1, 0.3, 0.1, 0.05)
#: Mean spacing [m] of poles/sign posts along each side.
POLE_SPACING = 15.0
#: Mean distance [m] of building fronts beyond 6 m (exponential); tuned against the 10–20 m and
#: 20–40 m range bins.
BUILDING_SETBACK = 5.0

CAR_PAINTS: tuple[tuple[float, float], ...] = ((0.07, 0.3), (0.22, 0.4), (0.45, 0.3))


@dataclass(frozen=True, slots=True)
class SceneParams:
    """Free constants of the scene model.

    The first five were tuned against the six real KITTI object sweeps (documented below); the world
    model's constants after them (issue 14) each carry their own comment: what they model, and the
    tuning-frame evidence (tracking sequence 0000 frames 0–76, means over simulator seeds 0–3, and the
    eight object frames; the held-out frames 77–153 chose nothing).

    Attributes
    ----------
    clutter_density
        Multiplier of the clutter rates (1 = tuned default; 0 = empty world, ground and labels only).
    cabin_transparency
        Probability that a beam passes through a car/van cabin (windows). Tuned against the points
        on each labelled car versus distance.
    ground_reflectivity
        Asphalt reflectivity; with the grazing incidence it sets where the ground thins out (range
        histogram 20–40 m and 40–80 m, fraction of ground returns).
    ground_roughness
        Amplitude [m] of each of the four ground waves (wavelengths 3–40 m); a few cm, the
        spread of real ground heights around a fitted plane.
    ground_slope
        Standard deviation of the per-scene ground slope along x and y [rad] (gentle).
    """

    clutter_density: float = 1.0
    cabin_transparency: float = 0.5
    ground_reflectivity: float = 0.15
    ground_roughness: float = 0.02
    ground_slope: float = 0.005
    # --- World-model constants of issue 14. Each was set on the TUNING frames only: frames 0-76 of
    # --- tracking sequence 0000 (the tracking part of ``mode=lidar_check``) and the 8 KITTI object frames;
    # --- the held-out frames 77-153 chose no value. "Tuning:" numbers are sim vs real, simulator seeds 0-3.
    #: Probability that a beam stopped by a labelled car or van (body or cabin) returns nothing: dark and
    #: specular paint, glass and chrome at oblique incidence, the rounded body inside its label box.
    #: Tuning: points per vehicle at 10-20 / 20-40 m 1.06 / 1.16 of real without it, 0.91 / 0.99 with it;
    #: object frames 0-5, power law at 20 m 1.25 -> 1.05 of real (seed 0).
    car_dropout: float = 0.15
    #: Fraction of each road side covered by the kerb band: garden fences and hedges right behind the
    #: pavement, in frontages of 4-24 m with gaps. Tuning: without it the mean range of the upper rings
    #: 0-15 is 33.0 m, the mean tile visibility 0.62 and the sparse-lidar false segments 32 per frame
    #: (object frames 32, real 52); with it 30.2 m, 0.57 and 59 (object frames 50) against real 28.3 m,
    #: 0.44 and 62. 2 m stretches of road side whose nearest structure is closer than 8 m and taller
    #: than 1.5 m: 52 % (real 48 %; object frames 59 %, real 46 %; seed 0). 0.7 closed the tracking frames a
    #: little more (visibility 0.54) but overshot the object frames (upper-ring range 24.1 m vs real
    #: 26.4 m, false segments +26 %).
    edge_coverage: float = 0.5
    #: Lateral offsets [m] (from the driven path) of the kerb band's fronts: pavement edge to front garden.
    #: Tuning: nearest road-side structure (median) 6.4 m, real 5.8 m (object frames 6.4 m, real 5.3 m;
    #: seed 0); parked cars, labelled, are the nearer ones.
    edge_offset: tuple[float, float] = (4.3, 7.5)
    #: Heights [m] of the kerb band's fences and hedges. Tuning: that nearest structure's height, median
    #: 2.15 m (real 2.06 m; object frames 2.27 m, real 2.19 m; seed 0); with 0.9-2.2 m VoxelJones fired
    #: on the car-high fence pieces (0.8 false positives per frame on fences, seed 0; 0.3 with these).
    edge_height: tuple[float, float] = (1.6, 3.0)
    #: Fraction of the kerb band's frontages that are hedges (the rest: garden fences). Set, not tuned
    #: finely: 0.35 gave more VoxelJones false positives on the tuning frames (2.7-3.8 vs 1.8-2.9 per frame
    #: for seeds 1-3), within the large seed-to-seed spread of that statistic.
    edge_hedge_fraction: float = 0.55
    #: Probability that a beam passes between the slats or mesh of a kerb-band fence (a partial occluder).
    #: Set, not tuned: 0.6 changed no tuning statistic beyond seed noise.
    fence_transmission: float = 0.35
    #: Mean free path [m] of a beam in loose foliage (tree crowns, shrubs): returns scatter through a
    #: crown's depth and thin foliage is often passed (it replaces the crowns' former 25 % per-beam
    #: transmission). Set, not tuned: the empty upper-ring pixels it leaves (tuning 5.8 %, seed 0; real
    #: 3.7 %) move less with it than with the layout.
    foliage_free_path: float = 1.0
    #: Side [m] of a foliage cell: one free path is drawn per cell of a foliage primitive (a leaf cluster),
    #: see :mod:`framework.lidar.raycast`. Tuning: with one draw per beam, neighbouring returns 2 cm apart
    #: jumped by tens of cm and the hedges alone split into 44 sparse-lidar false segments per frame
    #: (seed 0, hedge free path 0.2 m; real total 62); with 0.3 m cells, 28.
    foliage_cell: float = 0.3
    #: Mean free path [m] in a clipped hedge (dense foliage: returns within a few tens of cm of its face).
    #: Tuning: sparse-lidar false segments per frame 59 (real 62; object frames 50, real 52); 0.4 m gave
    #: 70 (seed 0), 0.1 m 47.
    hedge_free_path: float = 0.2
    #: Mean spacing [m] along each road side of shrub clumps (3-7 irregular foliage boxes, 70 % below
    #: 1.6 m). Tuning: VoxelJones fires on clumps 30-50 m out; at 8 m and 16 m they gave 3.1 and 1.9
    #: false positives per frame (seed 0, other settings of the time) against 1.2 real. At 24 m they add
    #: 2.5 false segments per frame and lower the mean visibility by 0.01.
    shrub_spacing: float = 24.0
    #: Mean distance [m] of shrub clumps beyond 5 m from the driven path (exponential): most stand in
    #: front gardens and verges, a few deep in the open areas seen through gaps. Set, not tuned.
    shrub_lateral_scale: float = 8.0
    #: Probability that a road-side stretch without a building front (tree row, hedge, wall, open) has
    #: houses behind it. Tuning: without them the upper rings' mean range is 31.3 m and the mean tile
    #: visibility 0.60, with them 30.2 m and 0.57 (real 28.3 m, 0.44); 0.8 moved nothing beyond seed
    #: noise (0.566 vs 0.571).
    rear_facade_probability: float = 0.5
    #: Front of those houses [m] from the driven path: minimum and mean excess (exponential). Set, not tuned.
    rear_facade_offset: tuple[float, float] = (10.0, 5.0)
    #: Probability that a 20-60 m stretch of each side has a background block (tree line, building
    #: block) 25-70 m out. Was 0.7, tuned with the former 120 m range cut; with the 80 m cut more of the
    #: sky above the horizon came out empty. Tuning: empty pixels of rings 0-8 5.8 % (seed 0; real 3.7 %);
    #: object frames, rings 0-15, 12 % (real 15 %; 9 % without the camera-cut frame 134).
    background_probability: float = 0.85
    #: Mean spacing [m] along each side of unlabelled parked car-sized boxes (skips, containers, cars the
    #: labels miss). VoxelJones fires on them: at the former 15 m they made 1.3-3.4 of the 2.3-4.7 false
    #: positives per frame of seeds 0-3 on the tuning frames with the old world (real 1.2), at 60 m 0-0.6.
    parked_spacing: float = 60.0


@dataclass(frozen=True, slots=True)
class Scene:
    """What the ray caster needs for one frame (velodyne frame).

    Attributes
    ----------
    prims
        ``(P, 12)`` primitive rows (layout in :mod:`framework.lidar.raycast`).
    ground
        Ground row (layout in :mod:`framework.lidar.raycast`).
    """

    prims: FloatArray
    ground: FloatArray


def _rng(seed: int, sequence: int, purpose: int) -> np.random.Generator:
    return np.random.default_rng([int(seed) & 0xFFFFFFFF, int(sequence) & 0xFFFFFFFF, purpose])


def bev_to_velo(calibration: Calibration) -> FloatArray:
    """``(4, 4)`` BEV frame (camera origin) → velodyne frame."""
    return np.linalg.inv(calibration.velo_to_rect) @ np.linalg.inv(RECT_TO_BEV)


def _transform_boxes(transform: FloatArray, centre: FloatArray, yaw: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Centres ``(N, 3)`` and yaws under a rigid ``transform`` (yaw-only: tilt is ignored)."""
    c = centre @ transform[:3, :3].T + transform[:3, 3]
    d = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], axis=1) @ transform[:3, :3].T
    return c, np.arctan2(d[:, 1], d[:, 0])


def _row(kind: int, c: NDArray, yaw: float, hx: float, hy: float, hz: float, refl: float, trans: float,
         obj: float, group: int, free_path: float = 0.0, dropout: float = 0.0) -> list[float]:
    return [kind, c[0], c[1], c[2], yaw, hx, hy, hz, refl, trans, obj, group, free_path, dropout]


def label_primitives(category: NDArray, boxes: Boxes, calibration: Calibration, object_key: NDArray, seed: int,
                     sequence: int, params: SceneParams) -> FloatArray:
    """Primitives of labelled objects in the velodyne frame.

    Cars and vans are a body box plus a narrower, shorter cabin box on top whose transmission is
    ``cabin_transparency``; trucks, trams and misc objects are single boxes; pedestrians are
    cylinders; cyclists a thin bicycle box plus a rider cylinder.

    Parameters
    ----------
    category
        ``(N,)`` category codes; DontCare rows are skipped.
    boxes
        BEV boxes with heights.
    object_key
        ``(N,)`` integer identity (track id, or the row index of an object frame): seeds the car's paint
        so a car keeps its colour over a sequence.
    """
    codes = CATEGORY_CODES
    n = len(boxes)
    if n == 0:
        return np.zeros((0, PRIM_COLUMNS))
    centre_bev = np.column_stack([boxes.bev[:, 0], boxes.bev[:, 1], boxes.z])
    centre, yaw = _transform_boxes(bev_to_velo(calibration), centre_bev, boxes.bev[:, 2])
    rows: list[list[float]] = []
    paints = np.array([p for p, _ in CAR_PAINTS])
    probs = np.array([w for _, w in CAR_PAINTS])
    for i in range(n):
        cat = int(category[i])
        if cat == codes["DontCare"]:
            continue
        hl, hw, hh = float(boxes.bev[i, 3]), float(boxes.bev[i, 4]), float(boxes.half_height[i])
        if hl <= 0 or hw <= 0 or hh <= 0:
            continue
        c, ya = centre[i], float(yaw[i])
        bottom = c[2] - hh
        fwd = np.array([np.cos(ya), np.sin(ya), 0.0])
        key = int(object_key[i])
        if cat in (codes["Car"], codes["Van"]):
            paint = float(paints[_rng(seed, sequence, 1000 + (key & 0xFFFFFF)).choice(len(paints), p=probs)])
            split, cab_len, cab_shift = (0.55, 0.52, -0.08) if cat == codes["Car"] else (0.45, 0.85, -0.05)
            clearance = 0.15
            body_h = 0.5 * (split * 2 * hh - clearance)
            body_c = np.array([c[0], c[1], bottom + clearance + body_h])
            rows.append(_row(BOX, body_c, ya, hl, hw, body_h, paint, 0.0, i, LABELLED, dropout=params.car_dropout))
            cab_h = 0.5 * (2 * hh * (1 - split))
            cab_c = np.array([c[0], c[1], bottom + 2 * hh * split + cab_h]) + cab_shift * hl * fwd
            rows.append(_row(BOX, cab_c, ya, cab_len * hl, 0.88 * hw, cab_h, 0.12, params.cabin_transparency, i,
                             LABELLED, dropout=params.car_dropout))
        elif cat in (codes["Pedestrian"], codes["Person_sitting"]):
            r = max(0.12, 0.8 * max(hl, hw))
            rows.append(_row(CYLINDER, c, 0.0, r, r, hh, 0.3, 0.1, i, LABELLED))
        elif cat == codes["Cyclist"]:
            bike_h = min(0.5, hh * 0.55)
            rows.append(_row(BOX, np.array([c[0], c[1], bottom + bike_h]), ya, hl, 0.12, bike_h, 0.35, 0.3, i,
                             LABELLED))
            rider_h = 0.5 * (2 * hh - 0.8)
            rows.append(_row(CYLINDER, np.array([c[0], c[1], bottom + 0.8 + rider_h]), 0.0, 0.25, 0.25, rider_h,
                             0.3, 0.05, i, LABELLED))
        else:  # Truck, Tram, Misc: tall boxes
            rows.append(_row(BOX, c, ya, hl, hw, hh, 0.4, 0.0, i, LABELLED))
    return np.array(rows, dtype=np.float64).reshape(-1, PRIM_COLUMNS)


def ego_primitives(sensor: SensorParams) -> FloatArray:
    """The recording car's own body as absorbing boxes (:data:`framework.lidar.sensor.KITTI_EGO_BOXES`)."""
    rows = []
    for x0, x1, y0, y1, z0, z1 in sensor.ego_boxes:
        c = np.array([(x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2])
        rows.append(_row(ABSORBER, c, 0.0, (x1 - x0) / 2, (y1 - y0) / 2, (z1 - z0) / 2, 0.0, 0.0, -1, EGO))
    return np.array(rows, dtype=np.float64).reshape(-1, PRIM_COLUMNS)


def ground_row(seed: int, sequence: int, sensor: SensorParams, params: SceneParams,
               velo_to_world: FloatArray) -> FloatArray:
    """Ground surface of one frame: the per-scene plane plus world-fixed roughness (four waves).

    The plane sits ``mount_height`` below the sensor in every frame (the road under the car) with a
    per-scene slope; the waves are evaluated at world coordinates so they do not move with the car.
    """
    rng = _rng(seed, sequence, 1)
    a, b = rng.normal(0.0, params.ground_slope, 2)
    offset = rng.normal(0.0, 0.02)
    wavelengths = np.array([3.0, 7.0, 17.0, 40.0])
    angles = rng.uniform(0, 2 * np.pi, 4)
    phases = rng.uniform(0, 2 * np.pi, 4)
    k = 2 * np.pi / wavelengths
    yaw = np.arctan2(velo_to_world[1, 0], velo_to_world[0, 0])
    head = [-sensor.mount_height + offset, a, b, params.ground_reflectivity, np.cos(yaw), np.sin(yaw),
            velo_to_world[0, 3], velo_to_world[1, 3], 4.0]
    waves = np.column_stack([np.full(4, params.ground_roughness), k * np.cos(angles), k * np.sin(angles), phases])
    out = np.array(head + waves.ravel().tolist(), dtype=np.float64)
    assert len(out) == GROUND_COLUMNS + 16
    return out


def ground_on_labels(ground: FloatArray, category: NDArray, boxes: Boxes, calibration: Calibration,
                     max_range: float = 45.0, max_slope: float = 0.05) -> FloatArray:
    """The ground row with its plane moved under the labelled objects' bottoms.

    The labels come from real drives whose roads are not the simulator's plane: without this,
    labelled cars float up to a metre above (or sink into) the simulated road, so a detector
    trained on real data, and any ground fit, sees them at the wrong height. With one or two
    objects in range only the height is fitted; with three or more, height and slopes (least
    squares, slopes clipped to ±``max_slope``). DontCare rows and objects beyond ``max_range`` are
    ignored; without any, the row is unchanged.
    """
    real = category != DONTCARE_CODE
    if boxes.z is None or boxes.half_height is None or not real.any():
        return ground
    bottom_bev = np.column_stack([boxes.bev[real, 0], boxes.bev[real, 1],
                                  boxes.z[real] - boxes.half_height[real], np.ones(int(real.sum()))])
    bottom = bottom_bev @ bev_to_velo(calibration).T
    near = np.hypot(bottom[:, 0], bottom[:, 1]) < max_range
    if not near.any():
        return ground
    x, y, z = bottom[near, 0], bottom[near, 1], bottom[near, 2]
    out = ground.copy()
    a, b = ground[1], ground[2]
    if len(z) >= 3:
        design = np.column_stack([np.ones_like(x), x, y])
        (_, a, b), *_ = np.linalg.lstsq(design, z, rcond=None)
        a, b = np.clip(a, -max_slope, max_slope), np.clip(b, -max_slope, max_slope)
    out[0] = float(np.median(z - a * x - b * y))
    out[1], out[2] = a, b
    return out


# ---------------------------------------------------------------------------------------------------
# Static clutter along the drive (world coordinates)
# ---------------------------------------------------------------------------------------------------

def _polyline(points: FloatArray, extend: float = 130.0, spacing: float = 2.0) -> FloatArray:
    """The trajectory ``(F, 3)`` resampled every ``spacing`` m, extended straight at both ends."""
    pts = np.asarray(points, dtype=np.float64)
    keep = [0]
    for i in range(1, len(pts)):
        if np.linalg.norm(pts[i, :2] - pts[keep[-1], :2]) >= 0.5:
            keep.append(i)
    pts = pts[keep]
    if len(pts) < 2:
        pts = np.array([pts[0], pts[0] + [1.0, 0.0, 0.0]])
    head = pts[0] - (pts[1] - pts[0]) / np.linalg.norm(pts[1, :2] - pts[0, :2]) * extend
    tail = pts[-1] + (pts[-1] - pts[-2]) / np.linalg.norm(pts[-1, :2] - pts[-2, :2]) * extend
    head[2], tail[2] = pts[0, 2], pts[-1, 2]
    pts = np.vstack([head, pts, tail])
    seg = np.linalg.norm(np.diff(pts[:, :2], axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    grid = np.arange(0.0, s[-1], spacing)
    return np.column_stack([np.interp(grid, s, pts[:, i]) for i in range(3)])


def _frames_along(line: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Unit tangents and left normals ``(S, 2)`` of a polyline."""
    t = np.gradient(line[:, :2], axis=0)
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-9)
    return t, np.column_stack([-t[:, 1], t[:, 0]])


def _track_coords(xy: FloatArray, line: FloatArray) -> tuple[NDArray, FloatArray]:
    """(nearest polyline index, signed lateral offset, left positive) of points ``(N, 2)``."""
    idx = np.empty(len(xy), np.int64)
    for a in range(0, len(xy), 2048):
        d = np.linalg.norm(xy[a:a + 2048, None, :] - line[None, :, :2], axis=2)
        idx[a:a + 2048] = np.argmin(d, axis=1)
    _, normal = _frames_along(line)
    lateral = np.einsum("ij,ij->i", xy - line[idx, :2], normal[idx])
    return idx, lateral


def _corners(bev: FloatArray) -> FloatArray:
    c, s = np.cos(bev[:, 2]), np.sin(bev[:, 2])
    sl, sw = np.array([1.0, -1, -1, 1]), np.array([1.0, 1, -1, -1])
    x = bev[:, :1] + c[:, None] * bev[:, 3:4] * sl - s[:, None] * bev[:, 4:5] * sw
    y = bev[:, 1:2] + s[:, None] * bev[:, 3:4] * sl + c[:, None] * bev[:, 4:5] * sw
    return np.stack([x, y], axis=-1)


def _overlaps(box: FloatArray, others: FloatArray, margin: float) -> bool:
    """True if the BEV rectangle ``box`` (x, y, yaw, hl, hw) overlaps any of ``others`` (+margin), by SAT."""
    if len(others) == 0:
        return False
    reach = np.hypot(box[3], box[4]) + np.hypot(others[:, 3], others[:, 4]) + margin
    near = np.hypot(others[:, 0] - box[0], others[:, 1] - box[1]) < reach
    if not near.any():
        return False
    grown = others[near].copy()
    grown[:, 3:5] += margin
    a = _corners(box[None])[0]
    bs = _corners(grown)
    for b in bs:
        separated = False
        for poly in (a, b):
            for k in range(2):
                edge = poly[k + 1] - poly[k]
                axis = np.array([-edge[1], edge[0]])
                pa, pb = a @ axis, b @ axis
                if pa.max() < pb.min() or pb.max() < pa.min():
                    separated = True
                    break
            if separated:
                break
        if not separated:
            return True
    return False


def sight_segments(sensors: FloatArray, targets: FloatArray) -> FloatArray:
    """``(K, 4)`` sight lines (x0, y0, x1, y1, world) from sensor positions to labelled objects.

    Each line stops 1.5 m short of the object's centre (its own box is not an obstruction).
    """
    sensors = np.asarray(sensors, dtype=np.float64).reshape(-1, 2)
    targets = np.asarray(targets, dtype=np.float64).reshape(-1, 2)
    if len(targets) == 0:
        return np.zeros((0, 4))
    d = targets - sensors
    length = np.linalg.norm(d, axis=1, keepdims=True)
    stop = np.clip(1.0 - 1.5 / np.maximum(length, 1e-9), 0.0, 1.0)
    return np.hstack([sensors, sensors + stop * d])


def _crosses(box: FloatArray, segments: FloatArray, margin: float) -> bool:
    """True if any segment ``(K, 4)`` meets the BEV rectangle ``box`` (x, y, yaw, hl, hw) grown by ``margin``.

    Exact (slab clipping in the rectangle's frame), so a thin fence cannot slip between samples of a line.
    """
    if len(segments) == 0:
        return False
    reach = np.hypot(box[3], box[4]) + margin
    lo = np.minimum(segments[:, :2], segments[:, 2:]) - reach
    hi = np.maximum(segments[:, :2], segments[:, 2:]) + reach
    near = (lo[:, 0] <= box[0]) & (box[0] <= hi[:, 0]) & (lo[:, 1] <= box[1]) & (box[1] <= hi[:, 1])
    if not near.any():
        return False
    seg = segments[near]
    c, s_ = np.cos(box[2]), np.sin(box[2])
    p0 = seg[:, :2] - box[:2]
    d = seg[:, 2:] - seg[:, :2]
    local_p = np.column_stack([c * p0[:, 0] + s_ * p0[:, 1], -s_ * p0[:, 0] + c * p0[:, 1]])
    local_d = np.column_stack([c * d[:, 0] + s_ * d[:, 1], -s_ * d[:, 0] + c * d[:, 1]])
    t0, t1 = np.zeros(len(seg)), np.ones(len(seg))
    ok = np.ones(len(seg), dtype=bool)
    for k, half in enumerate((box[3] + margin, box[4] + margin)):
        pk, dk = local_p[:, k], local_d[:, k]
        flat = np.abs(dk) < 1e-12
        ok &= ~flat | (np.abs(pk) <= half)
        with np.errstate(divide="ignore", invalid="ignore"):
            ta, tb = (-half - pk) / dk, (half - pk) / dk
        t0 = np.where(flat, t0, np.maximum(t0, np.minimum(ta, tb)))
        t1 = np.where(flat, t1, np.minimum(t1, np.maximum(ta, tb)))
    return bool((ok & (t0 <= t1)).any())


def build_static_world(trajectory: FloatArray, obstacles: FloatArray, seed: int, sequence: int,
                       sensor: SensorParams, density: float = 1.0, sight: FloatArray | None = None,
                       params: SceneParams | None = None) -> FloatArray:
    """Seeded static clutter along a drive, in world coordinates.

    Parameters
    ----------
    trajectory
        ``(F, 3)`` world positions of the sensor over the drive.
    obstacles
        ``(N, 5)`` world BEV boxes (x, y, yaw, half length, half width)
        of every labelled object at every frame; clutter never overlaps them (0.5 m margin), and
        clutter on the same side of the road within 10 m along the road is pushed behind them.
    sight
        ``(K, 4)`` world sight lines from the sensor to labelled objects (:func:`sight_segments`);
        clutter crossing any of them (0.3 m margin) is not placed, so the static world never hides a
        labelled object (they were labelled because they are seen).
    density
        Multiplier of all clutter rates; 0 gives an empty world.
    params
        The world model's constants (:class:`SceneParams`; defaults if not given). Its
        ``clutter_density`` is not used: ``density`` is.

    Returns
    -------
    ``(P, 12)`` primitives in world coordinates (z of a primitive is relative to the road under the
    sensor's trajectory: bases reach 1 m below the road so that a sloped ground never leaves a gap).

    Why these rates: on the six real sweeps about 85 % of the beams above the horizon return
    (points per ring of the upper lasers), so both sides of a KITTI street are mostly built up or
    wooded; building fronts 6–20 m to the side, trees and hedges in between, a pole or sign every
    ~25 m and a parked container every ~60 m. On top of that (issue 14, :class:`SceneParams`): the
    kerb band, houses behind the open stretches and shrub clumps, each from its own random stream,
    so switching one off leaves the rest of the world as it was.

    Bends: a row of facades 15 m outside a 20 m-radius bend is 1.75 times as long as the road beside
    it; boxes and spacings along a side are stretched by that factor (1 − side·lateral·curvature,
    clipped to 0.25–4), so rows keep their coverage round bends instead of leaving ~40 % gaps outside
    and piling up inside.
    """
    line = _polyline(trajectory)
    tangent, normal = _frames_along(line)
    n_line = len(line)
    obs = np.asarray(obstacles, dtype=np.float64).reshape(-1, 5)
    if len(obs):
        obs_idx, obs_lat = _track_coords(obs[:, :2], line)
        obs_reach = np.abs(obs_lat) + np.hypot(obs[:, 3], obs[:, 4])
    else:
        obs_idx, obs_lat, obs_reach = np.zeros(0, np.int64), np.zeros(0), np.zeros(0)
    params = params or SceneParams()
    rng = _rng(seed, sequence, 2)
    rows: list[list[float]] = []
    placed: list[FloatArray] = []
    base = -sensor.mount_height - 1.0
    spacing = 2.0

    def min_offset(i0: int, i1: int, side: int) -> float:
        if len(obs_idx) == 0:
            return 0.0
        sel = (obs_idx >= i0 - 5) & (obs_idx <= i1 + 5) & (np.sign(obs_lat) == side)
        return float(obs_reach[sel].max()) + 1.0 if sel.any() else 0.0

    sight_lines = np.zeros((0, 4)) if sight is None else np.asarray(sight, dtype=np.float64).reshape(-1, 4)
    heading = np.unwrap(np.arctan2(tangent[:, 1], tangent[:, 0]))
    curvature = np.gradient(heading) / spacing  # 1/m, positive for left turns

    def stretch(s_idx: float, side: int, lateral: float) -> float:
        """Length at ``lateral`` m to one ``side`` per metre of driven path (>1 outside a bend, <1 inside).

        Road-side rows keep their coverage round bends: a building row 15 m outside a 20 m-radius bend
        is 1.75 times as long as the road beside it (it used to leave 40 % gaps there and pile up inside).
        """
        i = int(np.clip(round(s_idx), 0, n_line - 1))
        return float(np.clip(1.0 - side * lateral * curvature[i], 0.25, 4.0))

    def place(kind: int, s_idx: float, side: int, lateral: float, along_half: float, across_half: float,
              height: float, refl: float, trans: float, z_bottom: float | None = None, radius_check: float = 0.0,
              free_path: float = 0.0, yaw_offset: float = 0.0, dropout: float = 0.0) -> bool:
        i = int(np.clip(round(s_idx), 0, n_line - 1))
        xy = line[i, :2] + side * lateral * normal[i]
        yaw = float(np.arctan2(tangent[i, 1], tangent[i, 0])) + yaw_offset
        footprint = np.array([xy[0], xy[1], yaw, along_half, across_half])
        if _overlaps(footprint, obs, 0.5):
            return False
        if _crosses(footprint, sight_lines, 0.3):
            return False
        if radius_check == 0.0:
            corners = _corners(footprint[None])[0]
            _, lat = _track_coords(corners, line)
            if np.abs(lat).min() < 4.0:
                return False
        zb = base if z_bottom is None else z_bottom
        hz = 0.5 * (height - (zb - (-sensor.mount_height)))
        cz = line[i, 2] + zb + hz
        if kind == CYLINDER:
            rows.append(_row(CYLINDER, np.array([xy[0], xy[1], cz]), 0.0, along_half, along_half, hz, refl, trans,
                             -1, CLUTTER, free_path, dropout))
        else:
            rows.append(_row(BOX, np.array([xy[0], xy[1], cz]), yaw, along_half, across_half, hz, refl, trans, -1,
                             CLUTTER, free_path, dropout))
        placed.append(footprint)
        return True

    if density <= 0:
        return np.zeros((0, PRIM_COLUMNS))
    open_segments: list[tuple[int, int, int, float]] = []  # (side, i0, i1, push) of the non-building segments
    for side in (1, -1):
        i = 0
        while i < n_line:
            seg_len = rng.uniform(12.0, 45.0)
            n_idx = max(2, int(seg_len / spacing))
            i1 = min(n_line - 1, i + n_idx)
            kind = rng.choice(5, p=KIND_PROBABILITIES)  # building, wall, trees, hedge, open
            if rng.uniform() > density:
                kind = 4
            push = min_offset(i, i1, side)
            if kind != 0:
                open_segments.append((side, i, i1, push))
            if kind == 0:  # building front(s): one box per 8–20 m of facade, offsets 6–20 m
                front = max(6.0 + rng.exponential(BUILDING_SETBACK), push)
                j = i
                while j < i1 and front < 30.0:
                    w = rng.uniform(8.0, 20.0) / spacing
                    depth = rng.uniform(6.0, 12.0)
                    lateral = front + depth / 2 + rng.normal(0, 0.3)
                    place(BOX, j + w / 2, side, lateral, w * spacing / 2 * stretch(j + w / 2, side, lateral) - 0.2,
                          depth / 2, rng.uniform(6.0, 18.0), rng.uniform(0.25, 0.5), 0.0)
                    j += w
            elif kind == 1:  # wall or fence
                off = max(rng.uniform(5.0, 12.0), push)
                place(BOX, (i + i1) / 2, side, off, (i1 - i) * spacing / 2 * stretch((i + i1) / 2, side, off), 0.15,
                      rng.uniform(1.2, 2.8),
                      rng.uniform(0.2, 0.45), 0.0 if rng.uniform() < 0.6 else 0.4)
            elif kind == 2:  # row of trees
                j = i + rng.uniform(0, 3)
                while j < i1:
                    off = max(rng.uniform(5.0, 13.0), push)
                    trunk_h = rng.uniform(1.8, 3.0)
                    r_crown = min(rng.uniform(2.0, 3.5), off - 4.1)  # crowns never overhang the corridor
                    if place(CYLINDER, j, side, off, rng.uniform(0.12, 0.3), 0.3, trunk_h + 0.5, 0.4, 0.0):
                        zc = -sensor.mount_height + trunk_h
                        place(CYLINDER, j, side, off, r_crown, r_crown, trunk_h + rng.uniform(2.5, 6.0), 0.45,
                              0.0, z_bottom=zc, radius_check=1.0, free_path=params.foliage_free_path)
                    j += rng.uniform(4.0, 8.0) / spacing / stretch(j, side, off)
            elif kind == 3:  # hedge
                off = max(rng.uniform(4.8, 8.0), push)
                place(BOX, (i + i1) / 2, side, off, (i1 - i) * spacing / 2 * stretch((i + i1) / 2, side, off),
                      rng.uniform(0.4, 0.8), rng.uniform(0.9, 1.8), 0.45, 0.0, free_path=params.hedge_free_path)
            i = i1 + 1
        # background: tree lines and building blocks 25–70 m to the side, seen through gaps (far bins)
        i = 0
        while i < n_line:
            n_idx = max(2, int(rng.uniform(20.0, 60.0) / spacing))
            i1 = min(n_line - 1, i + n_idx)
            if rng.uniform() < params.background_probability * min(density, 1.0):
                off = max(25.0 + rng.exponential(15.0), push_far := min_offset(i, i1, side))
                if push_far < 70.0:
                    place(BOX, (i + i1) / 2, side, off + 5.0,
                          (i1 - i) * spacing / 2 * stretch((i + i1) / 2, side, off + 5.0), 5.0,
                          rng.uniform(8.0, 20.0), rng.uniform(0.3, 0.5), 0.1)
            i = i1 + 1
        # poles and sign posts near the road edge
        j = rng.exponential(POLE_SPACING / spacing)
        while j < n_line and density > 0:
            off = max(rng.uniform(4.3, 6.5), min_offset(int(j), int(j), side))
            if off < 12.0:
                if rng.uniform() < 0.6:
                    place(CYLINDER, j, side, off, rng.uniform(0.08, 0.15), 0.1, rng.uniform(4.0, 9.0), 0.5, 0.0)
                else:
                    if place(CYLINDER, j, side, off, 0.05, 0.05, 2.2, 0.5, 0.0):
                        place(BOX, j, side, off, 0.35, 0.03, 2.9, 0.9, 0.0, z_bottom=-sensor.mount_height + 2.1,
                              radius_check=1.0)
            j += rng.exponential(POLE_SPACING / spacing / density)
        # parked containers / car-sized boxes, irregular
        j = rng.exponential(params.parked_spacing / spacing)
        while j < n_line:
            off = max(rng.uniform(4.8, 7.5), min_offset(int(j), int(j), side))
            if off < 14.0:
                place(BOX, j, side, off, rng.uniform(1.8, 3.0), rng.uniform(0.85, 1.2), rng.uniform(1.4, 2.6),
                      rng.uniform(0.1, 0.5), 0.0)
            j += rng.exponential(params.parked_spacing / spacing / density)
    _rear_facades(place, stretch, _rng(seed, sequence, 5), open_segments, spacing, density, params)
    _kerb_band(place, stretch, _rng(seed, sequence, 3), n_line, spacing, density, params)
    _shrubs(place, stretch, _rng(seed, sequence, 4), n_line, spacing, density, params)
    return np.array(rows, dtype=np.float64).reshape(-1, PRIM_COLUMNS)


def _rear_facades(place, stretch, rng: np.random.Generator, segments: list[tuple[int, int, int, float]], spacing: float,
                  density: float, params: SceneParams) -> None:
    """Houses behind the tree rows, hedges, walls and open stretches (:attr:`SceneParams.rear_facade_probability`)."""
    lo, scale = params.rear_facade_offset
    for side, i0, i1, push in segments:
        if rng.uniform() >= params.rear_facade_probability * min(density, 1.0):
            continue
        front = max(lo + rng.exponential(scale), push)
        if front >= 30.0:
            continue
        j = float(i0)
        while j < i1:
            w = rng.uniform(8.0, 20.0) / spacing
            if rng.uniform() < 0.8:  # a gap between houses now and then
                depth = rng.uniform(6.0, 12.0)
                lateral = front + depth / 2 + rng.normal(0, 0.5)
                place(BOX, j + w / 2, side, lateral, w * spacing / 2 * stretch(j + w / 2, side, lateral) - 0.2,
                      depth / 2, rng.uniform(5.0, 15.0), rng.uniform(0.25, 0.5), 0.0)
            j += w


def _kerb_band(place, stretch, rng: np.random.Generator, n_line: int, spacing: float, density: float,
               params: SceneParams) -> None:
    """Garden fences and hedges right behind the pavement on both sides (:attr:`SceneParams.edge_coverage`).

    A property's frontage (one run of the band) is 4–24 m long and built of 1.5–4 m pieces, so the
    sight-line and label checks remove single pieces and leave realistic gaps. (Low kerb walls,
    0.5–1.2 m, were tried and dropped: VoxelJones fired on 1–3 m pieces of them, one false positive
    per tuning frame with seed 3.)
    """
    coverage = min(params.edge_coverage * density, 0.98)
    if coverage <= 0:
        return
    mean_run = 14.0
    mean_gap = mean_run * (1.0 - coverage) / coverage
    lo_off, hi_off = params.edge_offset
    lo_h, hi_h = params.edge_height
    for side in (1, -1):
        j = rng.exponential(mean_gap / spacing)
        while j < n_line:
            run = rng.uniform(4.0, 24.0) / spacing
            kind = 1 if rng.uniform() < params.edge_hedge_fraction else 0  # hedge or fence
            off = rng.uniform(lo_off, hi_off)
            height = rng.uniform(lo_h, hi_h)
            refl = rng.uniform(0.2, 0.5)
            depth = rng.uniform(0.3, 0.7)
            end = j + run
            while j < end:
                piece = min(rng.uniform(1.5, 4.0) / spacing, end - j + 0.25)
                mid = j + piece / 2
                half_len = piece * spacing / 2 * stretch(mid, side, off)
                if kind == 0:  # fence: thin, see-through between slats
                    place(BOX, mid, side, off, half_len, 0.04, height + rng.normal(0, 0.05), refl,
                          params.fence_transmission)
                else:  # hedge: foliage, a slightly uneven top and face along one frontage
                    place(BOX, mid, side, off + depth + rng.normal(0, 0.05), half_len, depth,
                          max(0.5, height + rng.normal(0, 0.1)), rng.uniform(0.35, 0.6), 0.0,
                          free_path=params.hedge_free_path)
                j += piece
            j += rng.exponential(mean_gap / spacing)


def _shrubs(place, stretch, rng: np.random.Generator, n_line: int, spacing: float, density: float,
            params: SceneParams) -> None:
    """Clumps of irregular foliage boxes along both sides (see :attr:`SceneParams.shrub_spacing`)."""
    if density <= 0 or params.shrub_spacing <= 0:
        return
    step = params.shrub_spacing / spacing / density
    for side in (1, -1):
        j = rng.exponential(step)
        while j < n_line:
            lateral = 5.0 + rng.exponential(params.shrub_lateral_scale)
            n_parts = int(rng.integers(3, 8))
            tall = rng.uniform() < 0.3
            for _ in range(n_parts):
                place(BOX, j + rng.normal(0, 0.5), side, max(5.0, lateral + rng.normal(0, 1.2)),
                      rng.uniform(0.2, 0.6), rng.uniform(0.2, 0.6),
                      rng.uniform(1.5, 4.0) if tall else rng.uniform(0.3, 1.6), rng.uniform(0.3, 0.6), 0.0,
                      free_path=params.foliage_free_path, yaw_offset=rng.uniform(0, np.pi))
            j += rng.exponential(step) / stretch(j, side, lateral)


def world_to_frame(world_prims: FloatArray, world_to_velo: FloatArray) -> FloatArray:
    """Re-express world primitives in one frame's velodyne frame (yaw-only)."""
    out = world_prims.copy()
    if len(out):
        c, yaw = _transform_boxes(world_to_velo, out[:, 1:4], out[:, 4])
        out[:, 1:4] = c
        out[:, 4] = yaw
    return out


def labelled_world_boxes(labels: list[tuple[NDArray, Boxes]], bev_to_world: list[FloatArray]) -> FloatArray:
    """``(N, 5)`` world BEV footprints of every labelled object of every frame."""
    parts = []
    for (_, boxes), transform in zip(labels, bev_to_world, strict=True):
        real = (boxes.bev[:, 3] > 0) & (boxes.bev[:, 4] > 0)  # DontCare rows have zero-size boxes
        if not real.any():
            continue
        bev = boxes.bev[real]
        centre = np.column_stack([bev[:, 0], bev[:, 1], np.zeros(len(bev))])
        c, yaw = _transform_boxes(transform, centre, bev[:, 2])
        parts.append(np.column_stack([c[:, :2], yaw, bev[:, 3:5]]))
    return np.vstack(parts) if parts else np.zeros((0, 5))
