"""Per-frame lidar scenes: ground, labelled objects and seeded static clutter, in the velodyne frame.

Why this shape: the ray caster (:mod:`framework.lidar.raycast`) wants one flat float64 table of
primitives per frame. Labelled objects move, so they are rebuilt each frame from the labels; the
static world (buildings, walls, poles, trees, hedges, parked containers) is generated ONCE per
drive in world coordinates along the driven trajectory and only re-expressed in each frame's
velodyne frame. That is what makes the clutter *persistent*: the same pole is seen from every frame
at the same world position, exactly the kind of object that produces the persistent false
detections the paper is about.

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
#: Probability that a beam passes through a tree crown (foliage).
CROWN_TRANSMISSION = 0.25
#: Mean spacing [m] of poles/sign posts and of parked car-sized boxes along each side.
POLE_SPACING, PARKED_SPACING = 15.0, 15.0
#: Probability that a 20–60 m stretch of each side has a background block 25–70 m out; tuned
#: against the 20–40 m and 40–80 m range bins (real KITTI streets are not closed canyons).
BACKGROUND_PROBABILITY = 0.7
#: Mean distance [m] of building fronts beyond 6 m (exponential); tuned against the 10–20 m and
#: 20–40 m range bins.
BUILDING_SETBACK = 5.0

CAR_PAINTS: tuple[tuple[float, float], ...] = ((0.07, 0.3), (0.22, 0.4), (0.45, 0.3))


@dataclass(frozen=True, slots=True)
class SceneParams:
    """Free constants of the scene model (tuned against the six real KITTI object sweeps).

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
         obj: float, group: int) -> list[float]:
    return [kind, c[0], c[1], c[2], yaw, hx, hy, hz, refl, trans, obj, group]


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
            rows.append(_row(BOX, body_c, ya, hl, hw, body_h, paint, 0.0, i, LABELLED))
            cab_h = 0.5 * (2 * hh * (1 - split))
            cab_c = np.array([c[0], c[1], bottom + 2 * hh * split + cab_h]) + cab_shift * hl * fwd
            rows.append(_row(BOX, cab_c, ya, cab_len * hl, 0.88 * hw, cab_h, 0.12, params.cabin_transparency, i,
                             LABELLED))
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


def sight_samples(sensors: FloatArray, targets: FloatArray, n: int = 12) -> FloatArray:
    """``(K·n, 2)`` points along the sight lines from sensor positions to labelled objects (world x, y).

    The line stops 1.5 m short of the object's centre (its own box is not an obstruction).
    """
    sensors = np.asarray(sensors, dtype=np.float64).reshape(-1, 2)
    targets = np.asarray(targets, dtype=np.float64).reshape(-1, 2)
    if len(targets) == 0:
        return np.zeros((0, 2))
    d = targets - sensors
    length = np.linalg.norm(d, axis=1, keepdims=True)
    stop = np.clip(1.0 - 1.5 / np.maximum(length, 1e-9), 0.0, 1.0)
    u = np.linspace(0.0, 1.0, n)[None, :, None] * stop[:, None, :]
    return (sensors[:, None, :] + u * d[:, None, :]).reshape(-1, 2)


def build_static_world(trajectory: FloatArray, obstacles: FloatArray, seed: int, sequence: int,
                       sensor: SensorParams, density: float = 1.0, sight: FloatArray | None = None
                       ) -> FloatArray:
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
        ``(K, 2)`` world points on the sight lines from the sensor to labelled objects
        (:func:`sight_samples`); clutter covering any of them (0.3 m margin) is not placed, so
        the static world never hides a labelled object (they were labelled because they are seen).
    density
        Multiplier of all clutter rates; 0 gives an empty world.

    Returns
    -------
    ``(P, 12)`` primitives in world coordinates (z of a primitive is relative to the road under the
    sensor's trajectory: bases reach 1 m below the road so that a sloped ground never leaves a gap).

    Why these rates: on the six real sweeps about 85 % of the beams above the horizon return
    (points per ring of the upper lasers), so both sides of a KITTI street are mostly built up or
    wooded; building fronts 6–20 m to the side, trees and hedges in between, a pole or sign every
    ~25 m and a parked container every ~60 m.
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

    def place(kind: int, s_idx: float, side: int, lateral: float, along_half: float, across_half: float,
              height: float, refl: float, trans: float, z_bottom: float | None = None, radius_check: float = 0.0,
              ) -> bool:
        i = int(np.clip(round(s_idx), 0, n_line - 1))
        xy = line[i, :2] + side * lateral * normal[i]
        yaw = float(np.arctan2(tangent[i, 1], tangent[i, 0]))
        footprint = np.array([xy[0], xy[1], yaw, along_half, across_half])
        if _overlaps(footprint, obs, 0.5):
            return False
        if sight is not None and len(sight):
            rel = sight - xy
            c, s_ = np.cos(yaw), np.sin(yaw)
            along = np.abs(c * rel[:, 0] + s_ * rel[:, 1])
            across = np.abs(-s_ * rel[:, 0] + c * rel[:, 1])
            if np.any((along < along_half + 0.3) & (across < across_half + 0.3)):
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
                             -1, CLUTTER))
        else:
            rows.append(_row(BOX, np.array([xy[0], xy[1], cz]), yaw, along_half, across_half, hz, refl, trans, -1,
                             CLUTTER))
        placed.append(footprint)
        return True

    if density <= 0:
        return np.zeros((0, PRIM_COLUMNS))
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
            if kind == 0:  # building front(s): one box per 8–20 m of facade, offsets 6–20 m
                front = max(6.0 + rng.exponential(BUILDING_SETBACK), push)
                j = i
                while j < i1 and front < 30.0:
                    w = rng.uniform(8.0, 20.0) / spacing
                    depth = rng.uniform(6.0, 12.0)
                    place(BOX, j + w / 2, side, front + depth / 2 + rng.normal(0, 0.3), w * spacing / 2 - 0.2,
                          depth / 2, rng.uniform(6.0, 18.0), rng.uniform(0.25, 0.5), 0.0)
                    j += w
            elif kind == 1:  # wall or fence
                off = max(rng.uniform(5.0, 12.0), push)
                place(BOX, (i + i1) / 2, side, off, (i1 - i) * spacing / 2, 0.15, rng.uniform(1.2, 2.8),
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
                              CROWN_TRANSMISSION, z_bottom=zc, radius_check=1.0)
                    j += rng.uniform(4.0, 8.0) / spacing
            elif kind == 3:  # hedge
                off = max(rng.uniform(4.8, 8.0), push)
                place(BOX, (i + i1) / 2, side, off, (i1 - i) * spacing / 2, rng.uniform(0.4, 0.8),
                      rng.uniform(0.9, 1.8), 0.45, 0.15)
            i = i1 + 1
        # background: tree lines and building blocks 25–70 m to the side, seen through gaps (far bins)
        i = 0
        while i < n_line:
            n_idx = max(2, int(rng.uniform(20.0, 60.0) / spacing))
            i1 = min(n_line - 1, i + n_idx)
            if rng.uniform() < BACKGROUND_PROBABILITY * min(density, 1.0):
                off = max(25.0 + rng.exponential(15.0), push_far := min_offset(i, i1, side))
                if push_far < 70.0:
                    place(BOX, (i + i1) / 2, side, off + 5.0, (i1 - i) * spacing / 2, 5.0, rng.uniform(8.0, 20.0),
                          rng.uniform(0.3, 0.5), 0.1)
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
        j = rng.exponential(PARKED_SPACING / spacing)
        while j < n_line:
            off = max(rng.uniform(4.8, 7.5), min_offset(int(j), int(j), side))
            if off < 14.0:
                place(BOX, j, side, off, rng.uniform(1.8, 3.0), rng.uniform(0.85, 1.2), rng.uniform(1.4, 2.6),
                      rng.uniform(0.1, 0.5), 0.0)
            j += rng.exponential(PARKED_SPACING / spacing / density)
    return np.array(rows, dtype=np.float64).reshape(-1, PRIM_COLUMNS)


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
