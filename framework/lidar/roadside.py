"""The road-side object families of the static world, each placed by one walk along the drive.

Split from :mod:`framework.lidar.static_world` (issue 16, item 6: functions of at most 80 lines). That
module owns the geometry of placing one object (:class:`~framework.lidar.static_world.RoadsideWorld`);
this one owns *what* is placed where. Each function draws from the random stream it is given in exactly
the order the single walk of old did, and :func:`~framework.lidar.static_world.build_static_world`
calls them in that order, so every cached sweep stays bit-identical (the cache manifests check it).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from framework.lidar.raycast import BOX, CYLINDER
from framework.lidar.scene import SceneParams

#: Clutter segment kinds along each road side: building, wall/fence, tree row, hedge, open.
#: Tuned against the points in the upper rings (0–23): about 85 % of the real beams above the
#: horizon return, so open stretches are rare.
KIND_PROBABILITIES = (0.45, 0.1, 0.3, 0.1, 0.05)
#: Mean spacing [m] of poles/sign posts along each side.
POLE_SPACING = 15.0
#: Mean distance [m] of building fronts beyond 6 m (exponential); tuned against the 10–20 m and
#: 20–40 m range bins.
BUILDING_SETBACK = 5.0

Segment = tuple[int, int, int, float]  #: (side, i0, i1, push) of one non-building stretch of a road side


class Placer(Protocol):
    """What the families need of the world they furnish (:class:`~framework.lidar.static_world.RoadsideWorld`)."""

    n_line: int
    spacing: float
    mount_height: float

    def place(self, kind: int, s_idx: float, side: int, lateral: float, along_half: float, across_half: float,
              height: float, refl: float, trans: float, z_bottom: float | None = None, radius_check: float = 0.0,
              free_path: float = 0.0, yaw_offset: float = 0.0, dropout: float = 0.0) -> bool: ...

    def stretch(self, s_idx: float, side: int, lateral: float) -> float: ...

    def min_offset(self, i0: int, i1: int, side: int) -> float: ...


def road_side(world: Placer, rng: np.random.Generator, side: int, density: float, params: SceneParams,
              open_segments: list[Segment]) -> None:
    """One side's near-road segments, background, poles and parked boxes, in the walk's draw order."""
    _segments(world, rng, side, density, params, open_segments)
    _background(world, rng, side, density, params)
    _poles(world, rng, side, density)
    _parked(world, rng, side, density, params)


def _segments(world: Placer, rng: np.random.Generator, side: int, density: float, params: SceneParams,
              open_segments: list[Segment]) -> None:
    """Buildings, walls, tree rows, hedges or nothing, segment after segment; the non-building ones are kept."""
    i = 0
    while i < world.n_line:
        seg_len = rng.uniform(12.0, 45.0)
        n_idx = max(2, int(seg_len / world.spacing))
        i1 = min(world.n_line - 1, i + n_idx)
        kind = rng.choice(5, p=KIND_PROBABILITIES)  # building, wall, trees, hedge, open
        if rng.uniform() > density:
            kind = 4
        push = world.min_offset(i, i1, side)
        if kind != 0:
            open_segments.append((side, i, i1, push))
        if kind == 0:  # building front(s): one box per 8–20 m of facade, offsets 6–20 m
            _buildings(world, rng, side, i, i1, push)
        elif kind == 1:  # wall or fence
            off = max(rng.uniform(5.0, 12.0), push)
            world.place(BOX, (i + i1) / 2, side, off,
                        (i1 - i) * world.spacing / 2 * world.stretch((i + i1) / 2, side, off), 0.15,
                        rng.uniform(1.2, 2.8),
                        rng.uniform(0.2, 0.45), 0.0 if rng.uniform() < 0.6 else 0.4)
        elif kind == 2:  # row of trees
            _trees(world, rng, side, i, i1, push, params)
        elif kind == 3:  # hedge
            off = max(rng.uniform(4.8, 8.0), push)
            world.place(BOX, (i + i1) / 2, side, off,
                        (i1 - i) * world.spacing / 2 * world.stretch((i + i1) / 2, side, off),
                        rng.uniform(0.4, 0.8), rng.uniform(0.9, 1.8), 0.45, 0.0, free_path=params.hedge_free_path)
        i = i1 + 1


def _buildings(world: Placer, rng: np.random.Generator, side: int, i: int, i1: int, push: float) -> None:
    """Building front(s) of one segment: one box per 8–20 m of facade, offsets 6–20 m."""
    front = max(6.0 + rng.exponential(BUILDING_SETBACK), push)
    j = i
    while j < i1 and front < 30.0:
        w = rng.uniform(8.0, 20.0) / world.spacing
        depth = rng.uniform(6.0, 12.0)
        lateral = front + depth / 2 + rng.normal(0, 0.3)
        world.place(BOX, j + w / 2, side, lateral,
                    w * world.spacing / 2 * world.stretch(j + w / 2, side, lateral) - 0.2,
                    depth / 2, rng.uniform(6.0, 18.0), rng.uniform(0.25, 0.5), 0.0)
        j += w


def _trees(world: Placer, rng: np.random.Generator, side: int, i: int, i1: int, push: float,
           params: SceneParams) -> None:
    """A row of trees along one segment: a trunk, and a crown above each trunk that could stand."""
    j = i + rng.uniform(0, 3)
    while j < i1:
        off = max(rng.uniform(5.0, 13.0), push)
        trunk_h = rng.uniform(1.8, 3.0)
        r_crown = min(rng.uniform(2.0, 3.5), off - 4.1)  # crowns never overhang the corridor
        if world.place(CYLINDER, j, side, off, rng.uniform(0.12, 0.3), 0.3, trunk_h + 0.5, 0.4, 0.0):
            zc = -world.mount_height + trunk_h
            world.place(CYLINDER, j, side, off, r_crown, r_crown, trunk_h + rng.uniform(2.5, 6.0), 0.45,
                        0.0, z_bottom=zc, radius_check=1.0, free_path=params.foliage_free_path)
        j += rng.uniform(4.0, 8.0) / world.spacing / world.stretch(j, side, off)


def _background(world: Placer, rng: np.random.Generator, side: int, density: float, params: SceneParams) -> None:
    """Background: tree lines and building blocks 25–70 m to the side, seen through gaps (far bins)."""
    i = 0
    while i < world.n_line:
        n_idx = max(2, int(rng.uniform(20.0, 60.0) / world.spacing))
        i1 = min(world.n_line - 1, i + n_idx)
        if rng.uniform() < params.background_probability * min(density, 1.0):
            off = max(25.0 + rng.exponential(15.0), push_far := world.min_offset(i, i1, side))
            if push_far < 70.0:
                world.place(BOX, (i + i1) / 2, side, off + 5.0,
                            (i1 - i) * world.spacing / 2 * world.stretch((i + i1) / 2, side, off + 5.0), 5.0,
                            rng.uniform(8.0, 20.0), rng.uniform(0.3, 0.5), 0.1)
        i = i1 + 1


def _poles(world: Placer, rng: np.random.Generator, side: int, density: float) -> None:
    """Poles and sign posts near the road edge."""
    j = rng.exponential(POLE_SPACING / world.spacing)
    while j < world.n_line and density > 0:
        off = max(rng.uniform(4.3, 6.5), world.min_offset(int(j), int(j), side))
        if off < 12.0:
            if rng.uniform() < 0.6:
                world.place(CYLINDER, j, side, off, rng.uniform(0.08, 0.15), 0.1, rng.uniform(4.0, 9.0), 0.5, 0.0)
            else:
                if world.place(CYLINDER, j, side, off, 0.05, 0.05, 2.2, 0.5, 0.0):
                    world.place(BOX, j, side, off, 0.35, 0.03, 2.9, 0.9, 0.0, z_bottom=-world.mount_height + 2.1,
                                radius_check=1.0)
        j += rng.exponential(POLE_SPACING / world.spacing / density)


def _parked(world: Placer, rng: np.random.Generator, side: int, density: float, params: SceneParams) -> None:
    """Parked containers / car-sized boxes, irregular."""
    j = rng.exponential(params.parked_spacing / world.spacing)
    while j < world.n_line:
        off = max(rng.uniform(4.8, 7.5), world.min_offset(int(j), int(j), side))
        if off < 14.0:
            world.place(BOX, j, side, off, rng.uniform(1.8, 3.0), rng.uniform(0.85, 1.2), rng.uniform(1.4, 2.6),
                        rng.uniform(0.1, 0.5), 0.0)
        j += rng.exponential(params.parked_spacing / world.spacing / density)


def rear_facades(world: Placer, rng: np.random.Generator, segments: list[Segment], density: float,
                 params: SceneParams) -> None:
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
            w = rng.uniform(8.0, 20.0) / world.spacing
            if rng.uniform() < 0.8:  # a gap between houses now and then
                depth = rng.uniform(6.0, 12.0)
                lateral = front + depth / 2 + rng.normal(0, 0.5)
                world.place(BOX, j + w / 2, side, lateral,
                            w * world.spacing / 2 * world.stretch(j + w / 2, side, lateral) - 0.2,
                            depth / 2, rng.uniform(5.0, 15.0), rng.uniform(0.25, 0.5), 0.0)
            j += w


def kerb_band(world: Placer, rng: np.random.Generator, density: float, params: SceneParams) -> None:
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
        j = rng.exponential(mean_gap / world.spacing)
        while j < world.n_line:
            run = rng.uniform(4.0, 24.0) / world.spacing
            kind = 1 if rng.uniform() < params.edge_hedge_fraction else 0  # hedge or fence
            off = rng.uniform(lo_off, hi_off)
            height = rng.uniform(lo_h, hi_h)
            refl = rng.uniform(0.2, 0.5)
            depth = rng.uniform(0.3, 0.7)
            end = j + run
            while j < end:
                piece = min(rng.uniform(1.5, 4.0) / world.spacing, end - j + 0.25)
                mid = j + piece / 2
                half_len = piece * world.spacing / 2 * world.stretch(mid, side, off)
                if kind == 0:  # fence: thin, see-through between slats
                    world.place(BOX, mid, side, off, half_len, 0.04, height + rng.normal(0, 0.05), refl,
                                params.fence_transmission)
                else:  # hedge: foliage, a slightly uneven top and face along one frontage
                    world.place(BOX, mid, side, off + depth + rng.normal(0, 0.05), half_len, depth,
                                max(0.5, height + rng.normal(0, 0.1)), rng.uniform(0.35, 0.6), 0.0,
                                free_path=params.hedge_free_path)
                j += piece
            j += rng.exponential(mean_gap / world.spacing)


def shrubs(world: Placer, rng: np.random.Generator, density: float, params: SceneParams) -> None:
    """Clumps of irregular foliage boxes along both sides (see :attr:`SceneParams.shrub_spacing`)."""
    if density <= 0 or params.shrub_spacing <= 0:
        return
    step = params.shrub_spacing / world.spacing / density
    for side in (1, -1):
        j = rng.exponential(step)
        while j < world.n_line:
            lateral = 5.0 + rng.exponential(params.shrub_lateral_scale)
            n_parts = int(rng.integers(3, 8))
            tall = rng.uniform() < 0.3
            for _ in range(n_parts):
                world.place(BOX, j + rng.normal(0, 0.5), side, max(5.0, lateral + rng.normal(0, 1.2)),
                            rng.uniform(0.2, 0.6), rng.uniform(0.2, 0.6),
                            rng.uniform(1.5, 4.0) if tall else rng.uniform(0.3, 1.6), rng.uniform(0.3, 0.6), 0.0,
                            free_path=params.foliage_free_path, yaw_offset=rng.uniform(0, np.pi))
            j += rng.exponential(step) / world.stretch(j, side, lateral)
