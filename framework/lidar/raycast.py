"""Numba ray casting of a scene of boxes, vertical cylinders and a rough ground (one HDL-64E sweep).

Why this design:

* **True occlusion** — every ray keeps the nearest hit over the ground and every candidate
  primitive, so a box behind a box gets no points.
* **Culling, not a BVH** — a sweep of the camera window is 64 lasers × ~850 azimuths; each
  primitive is assigned to the azimuth columns its bounding circle spans (a CSR list built per
  sweep) and carries an elevation interval, so a ray only tests the few primitives in its column.
  With a few hundred primitives per frame that is a few million cheap slab tests per sweep.
* **Counter-based randomness** — every random number is a SplitMix64 hash of (seed, laser,
  azimuth index, primitive, stream), never a global generator, so a scene and a seed give the same
  sweep byte for byte whatever the order of evaluation.

Primitive rows (``(P, PRIM_COLUMNS)`` float64), velodyne frame (x forward, y left, z up):
``kind, cx, cy, cz, yaw, hx, hy, hz, reflectivity, transmission, object_id, group, free_path, dropout``,
where ``kind`` is :data:`BOX`, :data:`CYLINDER` (``hx`` is the radius) or :data:`ABSORBER` (a box that
returns nothing: the recording car's own body). ``transmission`` is the probability that a beam passes
through the primitive (car windows, fence gaps). ``free_path`` > 0 makes the primitive a *volume*
(foliage: crowns, hedges, shrubs): a beam entering it stops after an exponential free path of that mean
length [m], so returns scatter through its depth and a beam whose path inside is short often passes
(probability exp(−path/free_path)); a solid surface has 0. The free path is drawn once per *foliage
cell* (a cube of side ``foliage_cell`` in the primitive's own frame, hashed from the primitive row and
the cell, not from the sweep seed): neighbouring beams that enter through one cell meet the same leaf
cluster, and a bush keeps its shape from frame to frame, as real foliage does. ``dropout`` is the
probability that a beam stopped by the primitive returns nothing (dark or specular paint, glass at
oblique incidence): unlike ``transmission`` the beam does not go on.

Ground row (``(GROUND_COLUMNS + 4 K,)``): ``c, a, b, reflectivity, cos, sin, tx, ty, K`` then ``K``
waves ``amplitude, kx, ky, phase``: z = c + a·x + b·y + Σ amplitude·sin(kx·X + ky·Y + phase) with
(X, Y) the WORLD coordinates of (x, y) (``X = cos·x − sin·y + tx``, ``Y = sin·x + cos·y + ty``), so the
roughness stays put while the car drives over it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

BOX, CYLINDER, ABSORBER = 0, 1, 2
PRIM_COLUMNS = 14
#: Columns of the two per-primitive beam properties added to the 12 geometric ones (see above).
FREE_PATH, DROPOUT = 12, 13
GROUND_COLUMNS = 9

#: Indices into the ``model`` vector of :func:`cast_sweep`.
MODEL_FIELDS = ("range_noise", "detect_range", "incidence_power", "detect_steepness", "random_loss",
                "min_range", "max_range", "foliage_cell")
#: Seed of the foliage cells' depths: fixed, not the sweep's, so a bush keeps its shape from frame to frame.
FOLIAGE_SEED = 0x5EED_F011

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


@njit(cache=True, inline="always")
def _mix(z: np.uint64) -> np.uint64:
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


@njit(cache=True)
def uniform(seed: int, laser: int, column: int, item: int, stream: int) -> float:
    """A uniform number in [0, 1) that depends only on its five integer arguments (SplitMix64)."""
    h = _mix(np.uint64(seed) * _GOLDEN + np.uint64(0x632BE59BD9B4E019))
    h = _mix(h ^ (np.uint64(laser) * _GOLDEN))
    h = _mix(h ^ (np.uint64(column) + np.uint64(0x1000193) * np.uint64(stream + 1)))
    h = _mix(h ^ (np.uint64(item + 7) * _M2))
    return float(h >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True)
def _normal(seed: int, laser: int, column: int, stream: int) -> float:
    """A standard normal number (Box–Muller on two counter-based uniforms)."""
    u1 = uniform(seed, laser, column, 0, stream)
    u2 = uniform(seed, laser, column, 1, stream)
    return math.sqrt(-2.0 * math.log(1.0 - u1)) * math.cos(2.0 * math.pi * u2)


@njit(cache=True)
def _ground_height(ground: NDArray, x: float, y: float) -> float:
    z = ground[0] + ground[1] * x + ground[2] * y
    wx = ground[4] * x - ground[5] * y + ground[6]
    wy = ground[5] * x + ground[4] * y + ground[7]
    for k in range(int(ground[8])):
        base = GROUND_COLUMNS + 4 * k
        z += ground[base] * math.sin(ground[base + 1] * wx + ground[base + 2] * wy + ground[base + 3])
    return z


@njit(cache=True)
def _hit_ground(ground: NDArray, dx: float, dy: float, dz: float) -> float:
    """Distance along the unit ray to the ground, or -1 (three fixed-point steps on the roughness)."""
    denom = dz - ground[1] * dx - ground[2] * dy
    if denom > -1e-6:
        return -1.0
    t = ground[0] / denom
    for _ in range(3):
        if t <= 0.0:
            return -1.0
        h = _ground_height(ground, t * dx, t * dy) - ground[1] * t * dx - ground[2] * t * dy
        t = h / denom
    return t


@njit(cache=True)
def _hit_box(p: NDArray, dx: float, dy: float, dz: float) -> tuple[float, float, float]:
    """(entry distance, |cos incidence|, exit distance) of the ray through the yawed box ``p``; entry -1 if missed."""
    c, s = math.cos(p[4]), math.sin(p[4])
    ox, oy, oz = -p[1], -p[2], -p[3]
    lox, loy = c * ox + s * oy, -s * ox + c * oy
    ldx, ldy = c * dx + s * dy, -s * dx + c * dy
    o = (lox, loy, oz)
    d = (ldx, ldy, dz)
    half = (p[5], p[6], p[7])
    t_near, t_far = -1e30, 1e30
    axis = -1
    for k in range(3):
        if abs(d[k]) < 1e-12:
            if abs(o[k]) > half[k]:
                return -1.0, 0.0, -1.0
            continue
        t1 = (-half[k] - o[k]) / d[k]
        t2 = (half[k] - o[k]) / d[k]
        if t1 > t2:
            t1, t2 = t2, t1
        if t1 > t_near:
            t_near, axis = t1, k
        if t2 < t_far:
            t_far = t2
        if t_near > t_far:
            return -1.0, 0.0, -1.0
    if t_near <= 1e-6 or axis < 0:
        return -1.0, 0.0, -1.0
    return t_near, abs(d[axis]), t_far


@njit(cache=True)
def _hit_cylinder(p: NDArray, dx: float, dy: float, dz: float) -> tuple[float, float]:
    """(distance, |cos incidence|) of the ray entering the vertical cylinder ``p``, -1 if missed."""
    ox, oy = -p[1], -p[2]
    r = p[5]
    zlo, zhi = p[3] - p[7], p[3] + p[7]
    a = dx * dx + dy * dy
    best, cosi = -1.0, 0.0
    if a > 1e-12:
        b = ox * dx + oy * dy
        cc = ox * ox + oy * oy - r * r
        disc = b * b - a * cc
        if disc >= 0.0:
            t = (-b - math.sqrt(disc)) / a
            if t > 1e-6:
                z = t * dz
                if zlo <= z <= zhi:
                    nx, ny = (ox + t * dx) / r, (oy + t * dy) / r
                    best, cosi = t, abs(nx * dx + ny * dy)
    if abs(dz) > 1e-12:
        for zc in (zlo, zhi):
            t = zc / dz
            if t > 1e-6 and (best < 0.0 or t < best):
                hx, hy = ox + t * dx, oy + t * dy
                if hx * hx + hy * hy <= r * r:
                    best, cosi = t, abs(dz)
    return best, cosi


@njit(cache=True)
def _foliage_depth(p: NDArray, row: int, x: float, y: float, z: float, cell: float) -> float:
    """Standard exponential depth of the foliage cell that contains the entry point (x, y, z) of row ``p``."""
    c, s = math.cos(p[4]), math.sin(p[4])
    px, py, pz = x - p[1], y - p[2], z - p[3]
    lx, ly = c * px + s * py, -s * px + c * py
    ix = int(math.floor(lx / cell)) + 100_000
    iy = int(math.floor(ly / cell)) + 100_000
    iz = int(math.floor(pz / cell)) + 100_000
    return -math.log(1.0 - uniform(FOLIAGE_SEED + row, ix, iy, iz, 17))


@njit(cache=True)
def _exit_cylinder(p: NDArray, dx: float, dy: float, dz: float, entry: float) -> float:
    """Distance at which a ray that entered the vertical cylinder ``p`` at ``entry`` leaves it."""
    ox, oy = -p[1], -p[2]
    r = p[5]
    zlo, zhi = p[3] - p[7], p[3] + p[7]
    out = 1e30
    a = dx * dx + dy * dy
    if a > 1e-12:
        b = ox * dx + oy * dy
        disc = b * b - a * (ox * ox + oy * oy - r * r)
        if disc >= 0.0:
            out = (-b + math.sqrt(disc)) / a
    if abs(dz) > 1e-12:
        for zc in (zlo, zhi):
            t = zc / dz
            if entry < t < out:
                out = t
    return max(out, entry)


@njit(cache=True)
def _columns(prims: NDArray, n_columns: int, az_start: float, az_step: float, max_range: float
             ) -> tuple[NDArray, NDArray, NDArray]:
    """CSR lists of the primitives whose bounding circle spans each azimuth column, plus elevation bounds."""
    n = prims.shape[0]
    lo = np.zeros(n, np.int64)
    hi = np.full(n, -1, np.int64)
    elev = np.empty((n, 2))
    for i in range(n):
        p = prims[i]
        rb = p[5] if int(p[0]) == CYLINDER else math.hypot(p[5], p[6])
        dc = math.hypot(p[1], p[2])
        zlo, zhi = p[3] - p[7], p[3] + p[7]
        if dc <= rb + 0.05:
            lo[i], hi[i] = 0, n_columns - 1
            elev[i, 0], elev[i, 1] = -math.pi, math.pi
            continue
        if dc - rb > max_range:
            continue
        half = math.asin(min(1.0, rb / dc))
        theta = math.atan2(p[2], p[1])
        # columns run from az_start downwards in steps of az_step
        j0 = int(math.ceil((az_start - (theta + half)) / az_step))
        j1 = int(math.floor((az_start - (theta - half)) / az_step))
        lo[i], hi[i] = max(j0, 0), min(j1, n_columns - 1)
        hmin, hmax = dc - rb, dc + rb
        elev[i, 1] = math.atan2(zhi, hmin if zhi > 0 else hmax)
        elev[i, 0] = math.atan2(zlo, hmin if zlo < 0 else hmax)
    counts = np.zeros(n_columns + 1, np.int64)
    for i in range(n):
        for j in range(lo[i], hi[i] + 1):
            counts[j + 1] += 1
    for j in range(n_columns):
        counts[j + 1] += counts[j]
    items = np.empty(counts[n_columns], np.int64)
    fill = counts[:-1].copy()
    for i in range(n):
        for j in range(lo[i], hi[i] + 1):
            items[fill[j]] = i
            fill[j] += 1
    return counts, items, elev


@njit(cache=True, inline="always")
def _nearest_hit(prims: NDArray, candidates: NDArray, elev: NDArray, e: float, dx: float, dy: float, dz: float,
                 seed: int, laser: int, j: int, cell: float, best: float, cosi: float, refl: float, best_id: int
                 ) -> tuple[float, float, float, int]:
    """The nearest echo along one ray among the column's ``candidates``, if nearer than ``best`` (the ground).

    Returns ``(range, cos incidence, reflectance, primitive row)``, the inputs unchanged when nothing is
    nearer. Inlined into :func:`cast_sweep` (the call is per ray), which keeps the draws and the float
    operations of the one loop it was split from.
    """
    for i in candidates:
        if e < elev[i, 0] or e > elev[i, 1]:
            continue
        p = prims[i]
        kind = int(p[0])
        if kind == CYLINDER:
            t, c = _hit_cylinder(p, dx, dy, dz)
            t_out = _exit_cylinder(p, dx, dy, dz, t) if t > 0.0 and p[FREE_PATH] > 0.0 else t
        else:
            t, c, t_out = _hit_box(p, dx, dy, dz)
        if t <= 0.0 or t >= best:
            continue
        if p[9] > 0.0 and uniform(seed, laser, j, i, 3) < p[9]:
            continue  # the beam passes through (window, gaps in a fence)
        if p[FREE_PATH] > 0.0:  # foliage: the beam stops somewhere inside, or passes
            t = t + p[FREE_PATH] * _foliage_depth(p, i, t * dx, t * dy, t * dz, cell)
            if t > t_out or t >= best:
                continue
            c = 0.5  # leaves face every way: a mean incidence
        best, cosi, refl, best_id = t, c, p[8], i
    return best, cosi, refl, best_id


@njit(cache=True)
def cast_sweep(prims: NDArray, ground: NDArray, elevations: NDArray, az_start: float, az_step: float,
               n_columns: int, seed: int, model: NDArray) -> tuple[NDArray, NDArray]:
    """Cast every (laser, azimuth) ray of one sweep.

    Parameters
    ----------
    prims, ground
        Scene, see the module docstring.
    elevations
        ``(L,)`` laser elevations [rad].
    az_start, az_step, n_columns
        Column j fires at azimuth ``az_start − j·az_step`` [rad].
    seed
        Seed of every random draw of this sweep.
    model
        Physics constants in the order of :data:`MODEL_FIELDS`.

    Returns
    -------
    points : ``(M, 4)`` float32 x, y, z, reflectance, ordered laser by laser then by column.
    hit_id : ``(M,)`` int64 primitive row of each point (-1 = ground), for tests and validation.
    """
    sigma, r_detect, k_inc, steep, loss, r_min, r_max = (model[0], model[1], model[2], model[3], model[4],
                                                        model[5], model[6])
    cell = model[7]
    n_lasers = elevations.shape[0]
    counts, items, elev = _columns(prims, n_columns, az_start, az_step, r_max)
    out = np.empty((n_lasers * n_columns, 4), np.float32)
    hit_id = np.empty(n_lasers * n_columns, np.int64)
    m = 0
    for laser in range(n_lasers):
        e = elevations[laser]
        ce, se = math.cos(e), math.sin(e)
        for j in range(n_columns):
            az = az_start - j * az_step
            dx, dy, dz = ce * math.cos(az), ce * math.sin(az), se
            best = _hit_ground(ground, dx, dy, dz)
            best_id = -1
            if best > 0.0:
                nx, ny = -ground[1], -ground[2]
                cosi = abs(nx * dx + ny * dy + dz) / math.sqrt(nx * nx + ny * ny + 1.0)
                refl = ground[3]
            else:
                best, cosi, refl = 1e30, 0.0, 0.0
            best, cosi, refl, best_id = _nearest_hit(prims, items[counts[j]:counts[j + 1]], elev, e, dx, dy, dz,
                                                     seed, laser, j, cell, best, cosi, refl, best_id)
            if best >= r_max or best < r_min:
                continue
            if best_id >= 0 and int(prims[best_id, 0]) == ABSORBER:
                continue
            if best_id >= 0 and prims[best_id, DROPOUT] > 0.0 and uniform(seed, laser, j, best_id, 19) < prims[
                    best_id, DROPOUT]:
                continue  # dark or specular surface: no echo
            # detection probability: a logistic in log(received power), power ∝ ρ·cos^k / r²
            power = refl * max(cosi, 1e-3) ** k_inc * (r_detect / best) ** 2
            p_det = (1.0 - loss) / (1.0 + power ** (-steep))
            if uniform(seed, laser, j, 0, 5) >= p_det:
                continue
            r = best + sigma * _normal(seed, laser, j, 11)
            out[m, 0] = r * dx
            out[m, 1] = r * dy
            out[m, 2] = r * dz
            value = refl * (0.35 + 0.65 * cosi) * (1.0 - 0.6 * min(best / r_max, 1.0))
            value += 0.02 * _normal(seed, laser, j, 13)
            out[m, 3] = min(1.0, max(0.0, value))
            hit_id[m] = best_id
            m += 1
    return out[:m].copy(), hit_id[:m].copy()
