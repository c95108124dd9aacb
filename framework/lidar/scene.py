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
coverage round bends (:func:`framework.lidar.static_world.build_static_world`). Their constants
are :class:`SceneParams` fields, tuned on the tuning frames only (frames 0–76 of sequence 0000, the
object frames).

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

from framework.ground_truth import CATEGORY_CODES
from framework.lidar.raycast import ABSORBER, BOX, CYLINDER, GROUND_COLUMNS, PRIM_COLUMNS
from framework.lidar.sensor import SensorParams
from framework.types import RECT_TO_BEV, Boxes, Calibration

DONTCARE_CODE = CATEGORY_CODES["DontCare"]

FloatArray = NDArray[np.float64]

#: Primitive groups (last column): labelled object, static clutter, the recording car.
LABELLED, CLUTTER, EGO = 0, 1, 2

#: Car paint classes (reflectivity, probability). Dark paint returns far fewer points: with the
#: detection model of :mod:`framework.lidar.raycast` a ρ = 0.08 car loses most returns beyond ~40 m.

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


def scene_rng(seed: int, sequence: int, purpose: int) -> np.random.Generator:
    return np.random.default_rng([int(seed) & 0xFFFFFFFF, int(sequence) & 0xFFFFFFFF, purpose])


def bev_to_velo(calibration: Calibration) -> FloatArray:
    """``(4, 4)`` BEV frame (camera origin) → velodyne frame."""
    return np.linalg.inv(calibration.velo_to_rect) @ np.linalg.inv(RECT_TO_BEV)


def transform_boxes(transform: FloatArray, centre: FloatArray, yaw: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Centres ``(N, 3)`` and yaws under a rigid ``transform`` (yaw-only: tilt is ignored)."""
    c = centre @ transform[:3, :3].T + transform[:3, 3]
    d = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], axis=1) @ transform[:3, :3].T
    return c, np.arctan2(d[:, 1], d[:, 0])


def object_row(kind: int, c: NDArray, yaw: float, hx: float, hy: float, hz: float, refl: float, trans: float,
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
    centre, yaw = transform_boxes(bev_to_velo(calibration), centre_bev, boxes.bev[:, 2])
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
            paint = float(paints[scene_rng(seed, sequence, 1000 + (key & 0xFFFFFF)).choice(len(paints), p=probs)])
            split, cab_len, cab_shift = (0.55, 0.52, -0.08) if cat == codes["Car"] else (0.45, 0.85, -0.05)
            clearance = 0.15
            body_h = 0.5 * (split * 2 * hh - clearance)
            body_c = np.array([c[0], c[1], bottom + clearance + body_h])
            rows.append(object_row(BOX, body_c, ya, hl, hw, body_h, paint, 0.0, i, LABELLED,
                                   dropout=params.car_dropout))
            cab_h = 0.5 * (2 * hh * (1 - split))
            cab_c = np.array([c[0], c[1], bottom + 2 * hh * split + cab_h]) + cab_shift * hl * fwd
            rows.append(object_row(BOX, cab_c, ya, cab_len * hl, 0.88 * hw, cab_h, 0.12, params.cabin_transparency, i,
                             LABELLED, dropout=params.car_dropout))
        elif cat in (codes["Pedestrian"], codes["Person_sitting"]):
            r = max(0.12, 0.8 * max(hl, hw))
            rows.append(object_row(CYLINDER, c, 0.0, r, r, hh, 0.3, 0.1, i, LABELLED))
        elif cat == codes["Cyclist"]:
            bike_h = min(0.5, hh * 0.55)
            rows.append(object_row(BOX, np.array([c[0], c[1], bottom + bike_h]), ya, hl, 0.12, bike_h, 0.35, 0.3, i,
                             LABELLED))
            rider_h = 0.5 * (2 * hh - 0.8)
            rows.append(object_row(CYLINDER, np.array([c[0], c[1], bottom + 0.8 + rider_h]), 0.0, 0.25, 0.25, rider_h,
                             0.3, 0.05, i, LABELLED))
        else:  # Truck, Tram, Misc: tall boxes
            rows.append(object_row(BOX, c, ya, hl, hw, hh, 0.4, 0.0, i, LABELLED))
    return np.array(rows, dtype=np.float64).reshape(-1, PRIM_COLUMNS)


def ego_primitives(sensor: SensorParams) -> FloatArray:
    """The recording car's own body as absorbing boxes (:data:`framework.lidar.sensor.KITTI_EGO_BOXES`)."""
    rows = []
    for x0, x1, y0, y1, z0, z1 in sensor.ego_boxes:
        c = np.array([(x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2])
        rows.append(object_row(ABSORBER, c, 0.0, (x1 - x0) / 2, (y1 - y0) / 2, (z1 - z0) / 2, 0.0, 0.0, -1, EGO))
    return np.array(rows, dtype=np.float64).reshape(-1, PRIM_COLUMNS)


def ground_row(seed: int, sequence: int, sensor: SensorParams, params: SceneParams,
               velo_to_world: FloatArray) -> FloatArray:
    """Ground surface of one frame: the per-scene plane plus world-fixed roughness (four waves).

    The plane sits ``mount_height`` below the sensor in every frame (the road under the car) with a
    per-scene slope; the waves are evaluated at world coordinates so they do not move with the car.
    """
    rng = scene_rng(seed, sequence, 1)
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
