"""The static world of a simulated drive: road-side clutter generated once, in world coordinates.

Split from :mod:`framework.lidar.scene` (issue 16: one job per module). The scene module builds each
frame's labelled objects, ground and recording car; this one builds what does *not* move — buildings,
walls and fences, tree rows, hedges, shrubs, poles and parked containers along both sides of the
driven trajectory — once per drive, and re-expresses it in each frame's velodyne frame. Generating it
in world coordinates is what makes the clutter persistent: the same pole is seen from every frame at
the same place, the kind of object behind the persistent false detections the paper is about.

Every random choice comes from :func:`framework.lidar.scene._rng` ``((seed, sequence, purpose))``, in the
same order as before the split, so sweeps are bit-identical (the simulator cache's manifests check it).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from framework.lidar.raycast import BOX, CYLINDER, PRIM_COLUMNS
from framework.lidar.scene import CLUTTER, SceneParams, _rng, _row, _transform_boxes
from framework.lidar.sensor import SensorParams
from framework.types import Boxes

FloatArray = NDArray[np.float64]

#: Clutter segment kinds along each road side: building, wall/fence, tree row, hedge, open.
#: Tuned against the points in the upper rings (0–23): about 85 % of the real beams above the
#: horizon return, so open stretches are rare.
KIND_PROBABILITIES = (0.45, 0.1, 0.3, 0.1, 0.05)
#: Mean spacing [m] of poles/sign posts along each side.
POLE_SPACING = 15.0
#: Mean distance [m] of building fronts beyond 6 m (exponential); tuned against the 10–20 m and
#: 20–40 m range bins.
BUILDING_SETBACK = 5.0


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

    Why one long function (about 180 lines): it walks each road side once, drawing every segment's
    kind, setback and objects from one random stream in a fixed order; the helpers below hold each
    object family, but the walk itself stays in one piece so that the draw order — and with it every
    cached sweep, verified bit for bit by the simulator cache — cannot change by accident.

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
