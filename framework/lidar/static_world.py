"""The static world of a simulated drive: road-side clutter generated once, in world coordinates.

Split from :mod:`framework.lidar.scene` (issue 16: one job per module). The scene module builds each
frame's labelled objects, ground and recording car; this one builds what does *not* move — buildings,
walls and fences, tree rows, hedges, shrubs, poles and parked containers along both sides of the
driven trajectory — once per drive, and re-expresses it in each frame's velodyne frame. Generating it
in world coordinates is what makes the clutter persistent: the same pole is seen from every frame at
the same place, the kind of object behind the persistent false detections the paper is about.

Every random choice comes from :func:`framework.lidar.scene.scene_rng` ``((seed, sequence, purpose))``, in the
same order as before the split, so sweeps are bit-identical (the simulator cache's manifests check it).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from framework.lidar import roadside
from framework.lidar.raycast import BOX, CYLINDER, PRIM_COLUMNS
from framework.lidar.scene import CLUTTER, SceneParams, object_row, scene_rng, transform_boxes
from framework.lidar.sensor import SensorParams
from framework.types import Boxes

FloatArray = NDArray[np.float64]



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

    It walks each road side once, drawing every segment's kind, setback and objects from one random
    stream in a fixed order (:func:`framework.lidar.roadside.road_side`, family by family), then adds
    the kerb band, rear facades and shrubs from their own streams; that order is what keeps every
    cached sweep bit-identical (the simulator cache checks it).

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
    if density <= 0:
        return np.zeros((0, PRIM_COLUMNS))
    params = params or SceneParams()
    world = RoadsideWorld(trajectory, obstacles, sight, sensor.mount_height)
    rng = scene_rng(seed, sequence, 2)
    open_segments: list[roadside.Segment] = []  # the non-building stretches, for the rear facades
    for side in (1, -1):
        roadside.road_side(world, rng, side, density, params, open_segments)
    roadside.rear_facades(world, scene_rng(seed, sequence, 5), open_segments, density, params)
    roadside.kerb_band(world, scene_rng(seed, sequence, 3), density, params)
    roadside.shrubs(world, scene_rng(seed, sequence, 4), density, params)
    return np.array(world.rows, dtype=np.float64).reshape(-1, PRIM_COLUMNS)


class RoadsideWorld:
    """The drive's road line and what is placed beside it: places one object where it may stand.

    Why a class: every object family (:mod:`framework.lidar.roadside`) places through the same checks
    (labelled objects, sight lines, the driving corridor) against the same road line, and the rows it
    accepts accumulate here in placement order — the order of the primitives in every sweep.
    """

    spacing = 2.0  #: metres between points of the resampled road line

    def __init__(self, trajectory: FloatArray, obstacles: FloatArray, sight: FloatArray | None,
                 mount_height: float) -> None:
        self.line = _polyline(trajectory)
        self.tangent, self.normal = _frames_along(self.line)
        self.n_line = len(self.line)
        self.mount_height = mount_height
        self.base = -mount_height - 1.0
        self.obs = np.asarray(obstacles, dtype=np.float64).reshape(-1, 5)
        if len(self.obs):
            self.obs_idx, self.obs_lat = _track_coords(self.obs[:, :2], self.line)
            self.obs_reach = np.abs(self.obs_lat) + np.hypot(self.obs[:, 3], self.obs[:, 4])
        else:
            self.obs_idx, self.obs_lat, self.obs_reach = np.zeros(0, np.int64), np.zeros(0), np.zeros(0)
        self.sight_lines = np.zeros((0, 4)) if sight is None else np.asarray(sight, dtype=np.float64).reshape(-1, 4)
        heading = np.unwrap(np.arctan2(self.tangent[:, 1], self.tangent[:, 0]))
        self.curvature = np.gradient(heading) / self.spacing  # 1/m, positive for left turns
        self.rows: list[list[float]] = []

    def min_offset(self, i0: int, i1: int, side: int) -> float:
        """How far out clutter must stand on ``side`` of line points ``i0..i1`` to stay behind labelled objects."""
        if len(self.obs_idx) == 0:
            return 0.0
        sel = (self.obs_idx >= i0 - 5) & (self.obs_idx <= i1 + 5) & (np.sign(self.obs_lat) == side)
        return float(self.obs_reach[sel].max()) + 1.0 if sel.any() else 0.0

    def stretch(self, s_idx: float, side: int, lateral: float) -> float:
        """Length at ``lateral`` m to one ``side`` per metre of driven path (>1 outside a bend, <1 inside).

        Road-side rows keep their coverage round bends: a building row 15 m outside a 20 m-radius bend
        is 1.75 times as long as the road beside it (it used to leave 40 % gaps there and pile up inside).
        """
        i = int(np.clip(round(s_idx), 0, self.n_line - 1))
        return float(np.clip(1.0 - side * lateral * self.curvature[i], 0.25, 4.0))

    def place(self, kind: int, s_idx: float, side: int, lateral: float, along_half: float, across_half: float,
              height: float, refl: float, trans: float, z_bottom: float | None = None, radius_check: float = 0.0,
              free_path: float = 0.0, yaw_offset: float = 0.0, dropout: float = 0.0) -> bool:
        """Add one primitive at line point ``s_idx``, ``lateral`` m to ``side``; False where it may not stand."""
        line, tangent = self.line, self.tangent
        i = int(np.clip(round(s_idx), 0, self.n_line - 1))
        xy = line[i, :2] + side * lateral * self.normal[i]
        yaw = float(np.arctan2(tangent[i, 1], tangent[i, 0])) + yaw_offset
        footprint = np.array([xy[0], xy[1], yaw, along_half, across_half])
        if _overlaps(footprint, self.obs, 0.5):
            return False
        if _crosses(footprint, self.sight_lines, 0.3):
            return False
        if radius_check == 0.0:
            corners = _corners(footprint[None])[0]
            _, lat = _track_coords(corners, line)
            if np.abs(lat).min() < 4.0:
                return False
        zb = self.base if z_bottom is None else z_bottom
        hz = 0.5 * (height - (zb - (-self.mount_height)))
        cz = line[i, 2] + zb + hz
        if kind == CYLINDER:
            self.rows.append(object_row(CYLINDER, np.array([xy[0], xy[1], cz]), 0.0, along_half, along_half, hz, refl,
                                        trans, -1, CLUTTER, free_path, dropout))
        else:
            self.rows.append(object_row(BOX, np.array([xy[0], xy[1], cz]), yaw, along_half, across_half, hz, refl,
                                        trans, -1, CLUTTER, free_path, dropout))
        return True


def world_to_frame(world_prims: FloatArray, world_to_velo: FloatArray) -> FloatArray:
    """Re-express world primitives in one frame's velodyne frame (yaw-only)."""
    out = world_prims.copy()
    if len(out):
        c, yaw = transform_boxes(world_to_velo, out[:, 1:4], out[:, 4])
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
        c, yaw = transform_boxes(transform, centre, bev[:, 2])
        parts.append(np.column_stack([c[:, :2], yaw, bev[:, 3:5]]))
    return np.vstack(parts) if parts else np.zeros((0, 5))
