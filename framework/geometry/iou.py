"""Exact overlap of oriented boxes: BEV intersection, BEV IoU, 3-D IoU and generalized 3-D IoU.

Why exact and why here: association (AB3DMOT's GIoU gate), evaluation (the 3-D IoU ≥ 0.25 match of
SPEC §2.4) and MOTP all rank pairs of boxes by overlap, and an approximate overlap moves matches at
the threshold. Every pair is therefore computed by polygon clipping, not by sampling or by an
axis-aligned bound.

Conventions are those of :mod:`framework.types`: a BEV row is ``(x, y, heading, half_length,
half_width)`` with **half** sizes; ``z`` is the box-centre height and ``half_height`` half the box
height. Corner order and orientation follow :func:`framework.geometry.bev.bev_corners`
(counter-clockwise).

Implementation notes
--------------------
* One numba ``@njit(cache=True)`` kernel loops over all pairs for every public function; the
  wrappers only check shapes and hand it contiguous float64 arrays, so it compiles exactly once.
* Both boxes of a pair are expressed relative to the first box's centre before clipping, so boxes
  far from the origin lose no precision to cancellation.
* Sutherland–Hodgman clipping computes the crossing point as ``p + t (q - p)`` with
  ``t = d_p / (d_p - d_q)`` where ``d_p`` and ``d_q`` have strictly opposite signs; the denominator
  can never vanish, which keeps nearly parallel edges harmless.
* A box of zero area overlaps nothing (intersection 0), so degenerate boxes give IoU 0, never NaN.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

#: Vertex capacity of the clipping buffers. Clipping a convex polygon by one half-plane adds at most
#: one vertex in exact arithmetic; rounding could, in principle, add one per edge, so the buffers
#: allow the worst case of doubling at each of the four clipping stages (4 · 2⁴).
_CLIP_CAPACITY = 64


@njit(cache=True)
def _corners(box: NDArray, cx: float, cy: float, out: NDArray) -> None:
    """Write the 4 corners of ``box`` relative to ``(cx, cy)`` into ``out`` (4, 2), counter-clockwise.

    Same order as :func:`framework.geometry.bev.bev_corners`: front-left, rear-left, rear-right,
    front-right.
    """
    c = math.cos(box[2])
    s = math.sin(box[2])
    x = box[0] - cx
    y = box[1] - cy
    lx, ly = c * box[3], s * box[3]  # half-length vector
    wx, wy = -s * box[4], c * box[4]  # half-width vector
    out[0, 0], out[0, 1] = x + lx + wx, y + ly + wy
    out[1, 0], out[1, 1] = x - lx + wx, y - ly + wy
    out[2, 0], out[2, 1] = x - lx - wx, y - ly - wy
    out[3, 0], out[3, 1] = x + lx - wx, y + ly - wy


@njit(cache=True)
def _polygon_area(pts: NDArray, n: int) -> float:
    """Signed shoelace area of the first ``n`` vertices of ``pts`` (positive when counter-clockwise)."""
    total = 0.0
    for i in range(n):
        j = i + 1 if i + 1 < n else 0
        total += pts[i, 0] * pts[j, 1] - pts[j, 0] * pts[i, 1]
    return 0.5 * total


@njit(cache=True)
def _clipped_area(subject: NDArray, clip: NDArray, buf_a: NDArray, buf_b: NDArray) -> float:
    """Area of the convex quadrilateral ``subject`` clipped by the convex CCW quadrilateral ``clip``.

    Sutherland–Hodgman: the subject is cut by the inner half-plane of each clip edge in turn. A point
    on an edge line counts as inside, so touching boxes keep a zero-area sliver rather than an empty
    polygon, which the area then reports as 0.
    """
    for i in range(4):
        buf_a[i, 0] = subject[i, 0]
        buf_a[i, 1] = subject[i, 1]
    src, dst = buf_a, buf_b
    n = 4
    for e in range(4):
        x0, y0 = clip[e, 0], clip[e, 1]
        f = e + 1 if e < 3 else 0
        ex, ey = clip[f, 0] - x0, clip[f, 1] - y0
        m = 0
        for i in range(n):
            j = i + 1 if i + 1 < n else 0
            px, py = src[i, 0], src[i, 1]
            qx, qy = src[j, 0], src[j, 1]
            dp = ex * (py - y0) - ey * (px - x0)
            dq = ex * (qy - y0) - ey * (qx - x0)
            if dp >= 0.0:
                dst[m, 0], dst[m, 1] = px, py
                m += 1
                if dq < 0.0:
                    t = dp / (dp - dq)
                    dst[m, 0], dst[m, 1] = px + t * (qx - px), py + t * (qy - py)
                    m += 1
            elif dq >= 0.0:
                t = dp / (dp - dq)
                dst[m, 0], dst[m, 1] = px + t * (qx - px), py + t * (qy - py)
                m += 1
        n = m
        if n < 3:
            return 0.0
        src, dst = dst, src
    return max(_polygon_area(src, n), 0.0)


@njit(cache=True)
def _pair_intersection(box_a: NDArray, box_b: NDArray, ca: NDArray, cb: NDArray, buf_a: NDArray,
                       buf_b: NDArray) -> float:
    """Exact BEV intersection area of two boxes (0 for far-apart or zero-area boxes)."""
    area_a = 4.0 * box_a[3] * box_a[4]
    area_b = 4.0 * box_b[3] * box_b[4]
    if area_a <= 0.0 or area_b <= 0.0:
        return 0.0
    dx = box_a[0] - box_b[0]
    dy = box_a[1] - box_b[1]
    reach = math.hypot(box_a[3], box_a[4]) + math.hypot(box_b[3], box_b[4])
    if dx * dx + dy * dy > reach * reach:
        return 0.0
    _corners(box_a, box_a[0], box_a[1], ca)
    _corners(box_b, box_a[0], box_a[1], cb)
    inter = _clipped_area(ca, cb, buf_a, buf_b)
    # Rounding can push the clipped area a few ulps above the smaller box (identical or nested boxes).
    return min(inter, area_a, area_b)


@njit(cache=True)
def _hull_area(pts: NDArray, n: int, order: NDArray, hull: NDArray) -> float:
    """Area of the convex hull of the first ``n`` points of ``pts`` (Andrew's monotone chain).

    ``order`` (n,) int and ``hull`` (2n, 2) are scratch buffers. Collinear points are dropped
    (``cross <= 0`` pops), which does not change the area.
    """
    for i in range(n):
        order[i] = i
    # Insertion sort by (x, y): n is 8, so this beats any general sort.
    for i in range(1, n):
        k = order[i]
        j = i - 1
        while j >= 0 and (pts[order[j], 0] > pts[k, 0]
                          or (pts[order[j], 0] == pts[k, 0] and pts[order[j], 1] > pts[k, 1])):
            order[j + 1] = order[j]
            j -= 1
        order[j + 1] = k
    h = 0
    for step in range(2):  # lower chain left to right, then upper chain right to left
        start = h
        for r in range(n):
            idx = order[r] if step == 0 else order[n - 1 - r]
            px, py = pts[idx, 0], pts[idx, 1]
            while h >= start + 2:
                ax, ay = hull[h - 2, 0], hull[h - 2, 1]
                bx, by = hull[h - 1, 0], hull[h - 1, 1]
                if (bx - ax) * (py - ay) - (by - ay) * (px - ax) <= 0.0:
                    h -= 1
                else:
                    break
            hull[h, 0], hull[h, 1] = px, py
            h += 1
        h -= 1  # the chain's last point is the next chain's first
    if h < 3:
        return 0.0
    return max(_polygon_area(hull, h), 0.0)


#: What :func:`_overlap_kernel` reports for each pair.
_INTERSECTION, _IOU, _GIOU = 0, 1, 2


@njit(cache=True)
def _overlap_kernel(a: NDArray, az: NDArray, ahh: NDArray, b: NDArray, bz: NDArray, bhh: NDArray, mode: int,
                    paired: bool) -> NDArray:
    """Intersection volume, 3-D IoU or generalized 3-D IoU of boxes ``a`` with boxes ``b``.

    One kernel serves every public function, so the clipping code is compiled once (cold numba
    compilation dominates short runs). BEV quantities are the 3-D ones of prisms of unit height,
    which the wrappers pass as ``z = 0, half_height = 0.5``.

    Parameters
    ----------
    a, az, ahh, b, bz, bhh
        ``(N, 5)``, ``(N,)``, ``(N,)`` and ``(M, 5)``, ``(M,)``, ``(M,)`` boxes, centre heights and
        half heights.
    mode
        ``_INTERSECTION``, ``_IOU`` or ``_GIOU``.
    paired
        Compare row i of ``a`` with row i of ``b`` only (``N == M``); the result is then ``(N, 1)``.

    Returns
    -------
    NDArray
        ``(N, M)`` or, when ``paired``, ``(N, 1)``.

    Notes
    -----
    The generalized form follows AB3DMOT (2022): ``I/U - (C - U)/C`` with ``C`` the area of the
    convex hull of both boxes' BEV corners times the union height (max top - min bottom). ``C`` is
    clamped to at least ``U`` (it is never smaller in exact arithmetic), and a pair whose enclosing
    volume is zero, which only two flat or needle-like boxes can have, scores -1: such boxes should
    never associate.
    """
    n, m = a.shape[0], b.shape[0]
    out = np.zeros((n, 1 if paired else m))
    ca = np.empty((4, 2))
    cb = np.empty((4, 2))
    buf_a = np.empty((_CLIP_CAPACITY, 2))
    buf_b = np.empty((_CLIP_CAPACITY, 2))
    pts = np.empty((8, 2))
    order = np.empty(8, np.int64)
    hull = np.empty((16, 2))
    for i in range(n):
        vol_a = 8.0 * a[i, 3] * a[i, 4] * ahh[i]
        top_a = az[i] + ahh[i]
        bot_a = az[i] - ahh[i]
        lo, hi = (i, i + 1) if paired else (0, m)
        for j in range(lo, hi):
            col = j - lo
            top_b = bz[j] + bhh[j]
            bot_b = bz[j] - bhh[j]
            overlap_h = min(top_a, top_b) - max(bot_a, bot_b)
            inter = 0.0
            if overlap_h > 0.0:
                inter = _pair_intersection(a[i], b[j], ca, cb, buf_a, buf_b) * overlap_h
            if mode == _INTERSECTION:
                out[i, col] = inter
                continue
            union = vol_a + 8.0 * b[j, 3] * b[j, 4] * bhh[j] - inter
            iou = inter / union if inter > 0.0 and union > 0.0 else 0.0
            if mode == _IOU:
                out[i, col] = iou
                continue
            # Corners relative to box a's centre, as for clipping (the hull area is translation-free).
            _corners(a[i], a[i, 0], a[i, 1], ca)
            _corners(b[j], a[i, 0], a[i, 1], cb)
            for k in range(4):
                pts[k, 0], pts[k, 1] = ca[k, 0], ca[k, 1]
                pts[k + 4, 0], pts[k + 4, 1] = cb[k, 0], cb[k, 1]
            enclosing = _hull_area(pts, 8, order, hull) * (max(top_a, top_b) - min(bot_a, bot_b))
            if enclosing <= 0.0:
                out[i, col] = -1.0
                continue
            enclosing = max(enclosing, union)
            out[i, col] = iou - (enclosing - union) / enclosing
    return out


@njit(cache=True)
def bev_iou_kernel(a: NDArray, b: NDArray) -> NDArray:
    """:func:`bev_iou_matrix` for numba code: contiguous ``(N, 5)`` and ``(M, 5)`` float64 boxes, no checks.

    The same kernel and arguments as :func:`bev_iou_matrix`, so the same bits.
    """
    return _overlap_kernel(a, np.zeros(a.shape[0]), np.full(a.shape[0], 0.5), b, np.zeros(b.shape[0]),
                           np.full(b.shape[0], 0.5), _IOU, False)


def _unit_prisms(bev: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """``bev`` with ``z = 0`` and ``half_height = 0.5``: 3-D overlap of these is the BEV overlap."""
    return bev, np.zeros(len(bev)), np.full(len(bev), 0.5)


def _bev_array(boxes: NDArray, name: str) -> NDArray:
    """``boxes`` as a contiguous ``(N, 5)`` float64 array; ``[]`` or ``np.zeros(0)`` become ``(0, 5)``."""
    arr = np.ascontiguousarray(boxes, dtype=np.float64)
    if arr.size == 0 and (arr.ndim == 1 or (arr.ndim == 2 and arr.shape[0] == 0)):
        return np.zeros((0, 5))
    if arr.ndim != 2 or arr.shape[1] != 5:
        raise ValueError(f"{name} must have shape (N, 5); got {arr.shape}")
    return arr


def _column(values: NDArray, n: int, name: str) -> NDArray:
    """``values`` as a contiguous ``(n,)`` float64 array."""
    arr = np.ascontiguousarray(values, dtype=np.float64).reshape(-1)
    if arr.shape[0] != n:
        raise ValueError(f"{name} has {arr.shape[0]} rows but its boxes have {n}")
    return arr


def bev_intersection_matrix(a: NDArray, b: NDArray) -> NDArray:
    """Exact BEV intersection areas of every box of ``a`` with every box of ``b``.

    Parameters
    ----------
    a, b
        ``(N, 5)`` and ``(M, 5)`` BEV boxes ``(x, y, heading, half_length, half_width)``.

    Returns
    -------
    NDArray
        ``(N, M)`` float64 areas [m²]. Pairs whose centres are further apart than the sum of their
        half-diagonals are 0 without clipping; zero-area boxes intersect nothing.
    """
    return _overlap_kernel(*_unit_prisms(_bev_array(a, "a")), *_unit_prisms(_bev_array(b, "b")), _INTERSECTION, False)


def bev_iou_matrix(a: NDArray, b: NDArray) -> NDArray:
    """BEV intersection over union of every box of ``a`` with every box of ``b``.

    Parameters
    ----------
    a, b
        ``(N, 5)`` and ``(M, 5)`` BEV boxes.

    Returns
    -------
    NDArray
        ``(N, M)`` float64 IoU in [0, 1]; 0 where either box has zero area.
    """
    return _overlap_kernel(*_unit_prisms(_bev_array(a, "a")), *_unit_prisms(_bev_array(b, "b")), _IOU, False)


def bev_iou_pairs(a: NDArray, b: NDArray) -> NDArray:
    """BEV IoU of row ``i`` of ``a`` with row ``i`` of ``b`` (matched pairs, e.g. for MOTP).

    Cheaper than the diagonal of :func:`bev_iou_matrix` when only matched pairs matter.

    Parameters
    ----------
    a, b
        ``(N, 5)`` BEV boxes each, aligned row by row.

    Returns
    -------
    NDArray
        ``(N,)`` float64 IoU.
    """
    a_arr, b_arr = _bev_array(a, "a"), _bev_array(b, "b")
    if len(a_arr) != len(b_arr):
        raise ValueError(f"paired boxes must have equal counts; got {len(a_arr)} and {len(b_arr)}")
    return _overlap_kernel(*_unit_prisms(a_arr), *_unit_prisms(b_arr), _IOU, True)[:, 0]


def _iou3d_args(a_bev: NDArray, a_z: NDArray, a_half_height: NDArray, b_bev: NDArray, b_z: NDArray,
                b_half_height: NDArray) -> tuple[NDArray, ...]:
    a = _bev_array(a_bev, "a_bev")
    b = _bev_array(b_bev, "b_bev")
    ahh = _column(a_half_height, len(a), "a_half_height")
    bhh = _column(b_half_height, len(b), "b_half_height")
    if np.any(ahh < 0) or np.any(bhh < 0):
        raise ValueError("half heights must be non-negative")
    return a, _column(a_z, len(a), "a_z"), ahh, b, _column(b_z, len(b), "b_z"), bhh


def iou3d_matrix(a_bev: NDArray, a_z: NDArray, a_half_height: NDArray, b_bev: NDArray, b_z: NDArray,
                 b_half_height: NDArray) -> NDArray:
    """3-D intersection over union of every box of ``a`` with every box of ``b``.

    The boxes are upright prisms, so the intersection volume is the BEV intersection area times the
    overlap of the vertical extents ``[z - half_height, z + half_height]``.

    Parameters
    ----------
    a_bev, b_bev
        ``(N, 5)`` and ``(M, 5)`` BEV boxes.
    a_z, b_z
        ``(N,)`` and ``(M,)`` box-centre heights [m].
    a_half_height, b_half_height
        ``(N,)`` and ``(M,)`` half heights [m].

    Returns
    -------
    NDArray
        ``(N, M)`` float64 IoU in [0, 1]; 0 where either box has zero volume.
    """
    return _overlap_kernel(*_iou3d_args(a_bev, a_z, a_half_height, b_bev, b_z, b_half_height), _IOU, False)


def giou3d_matrix(a_bev: NDArray, a_z: NDArray, a_half_height: NDArray, b_bev: NDArray, b_z: NDArray,
                  b_half_height: NDArray) -> NDArray:
    """Generalized 3-D IoU (AB3DMOT 2022) of every box of ``a`` with every box of ``b``.

    ``GIoU = I/U - (C - U)/C`` where ``C`` is the area of the convex hull of the 8 BEV corners of
    both boxes times the union height (max top - min bottom). Unlike IoU it keeps ranking disjoint
    pairs by how far apart they are, which is why AB3DMOT associates with it.

    Parameters
    ----------
    a_bev, a_z, a_half_height, b_bev, b_z, b_half_height
        As for :func:`iou3d_matrix`.

    Returns
    -------
    NDArray
        ``(N, M)`` float64 GIoU in [-1, 1]; -1 for a pair whose enclosing volume is zero.
    """
    return _overlap_kernel(*_iou3d_args(a_bev, a_z, a_half_height, b_bev, b_z, b_half_height), _GIOU, False)
