"""The mono3d geometry checked on the labelled Cars of the embedded real KITTI object frames.

The labels' own 2-D boxes go through the detector's geometry (:func:`plugins.detectors.mono3d.detector.measure`:
camera rays, ground, car height, centre offsets, range fusion), so the errors are the geometry's alone, without
any detector error. Why its own module: it needs the detector (``measure``, ``Mono3DParams``) and the geometry
both, so inside :mod:`plugins.detectors.mono3d.geometry` it closed an import cycle with the detector.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from framework.api import InputError
from framework.geometry.grid import GridSpec
from framework.kitti.calib import read_calibration
from framework.kitti.lidar import read_velodyne
from framework.kitti.parsing import read_text, split_lines
from framework.lidar.ground import fit_ground
from framework.lidar.objects import object_paths
from framework.lidar.points import velodyne_to_bev
from plugins.detectors.mono3d.detector import measure
from plugins.detectors.mono3d.params import Mono3DParams

FloatArray = NDArray[np.float64]

#: Range bins [m] of :func:`geometry_report`.
REPORT_BINS: tuple[float, ...] = (0.0, 10.0, 20.0, 30.0, 45.0, 80.0)


def object_frame_cars(object_root: str | Path, indices: Iterable[int] = range(6)) -> list[dict]:
    """Labelled Cars of KITTI object frames: ``label_2`` image boxes, BEV centres, calibration, lidar.

    Why a reader here: :func:`plugins.detectors.voxeljones.table.real_object_frames` keeps only the
    box height of the 2-D label, and the geometry check needs the whole image box. Frames without
    a label file are skipped; ``lidar`` is None when the frame has no velodyne sweep (at ``velodyne_path``).
    """
    out = []
    for index in indices:
        paths = object_paths(object_root, index)
        if not paths["label"].is_file():
            continue
        lines = split_lines(paths["label"], read_text(paths["label"]), (15, 16), [f"column {k}" for k in range(16)],
                            "15 space-separated label_2 columns (type truncated occluded alpha x1 y1 x2 y2 h w l x y z "
                            "rot_y)")
        cars = lines.strings(0) == "Car"
        numbers = lines.floats(range(1, 15))[cars]
        xyz = numbers[:, 10:13]
        out.append({"index": index, "bbox2d": numbers[:, 3:7], "xy": np.column_stack([xyz[:, 2], -xyz[:, 0]]),
                    "calibration": read_calibration(paths["calib"]),
                    "lidar": read_velodyne(paths["velodyne"]) if paths["velodyne"].is_file() else None,
                    "velodyne_path": paths["velodyne"]})
    return out


def geometry_errors(frames: list[dict], params: object | None = None, ground: str = "flat") -> dict[str, FloatArray]:
    """Per-car errors of the detector's geometry (:func:`~plugins.detectors.mono3d.detector.measure`).

    ``ground`` is ``flat`` or ``lidar`` (per-tile planes fitted to the frame's own sweep). Returns
    ``range`` (label range [m]), ``range_error`` (measured − label range [m], the detector's range
    as ``params.range_method`` makes it), ``ground_range_error`` and ``height_range_error`` (the
    two ranges before fusion; NaN where unusable), ``bearing_error`` (measured − label bearing
    [rad]), ``range_std`` (the measurement's std along the line of sight [m]), ``source``,
    ``valid`` and ``bottom_cut``.
    """
    params = params or Mono3DParams()
    grid = GridSpec()
    keys = ("range", "range_error", "ground_range_error", "height_range_error", "bearing_error", "range_std",
            "source", "valid", "bottom_cut")
    parts: dict[str, list[NDArray]] = {k: [] for k in keys}
    for f in frames:
        if not len(f["bbox2d"]):
            continue
        planes = None
        if ground == "lidar":
            if f["lidar"] is None:
                raise InputError(f["velodyne_path"], "geometry check with lidar ground: no velodyne sweep")
            planes = fit_ground(velodyne_to_bev(f["lidar"], f["calibration"]), grid)
        m = measure(f["bbox2d"], f["calibration"], params, planes, grid)
        r_true = np.hypot(f["xy"][:, 0], f["xy"][:, 1])
        b_true = np.arctan2(f["xy"][:, 1], f["xy"][:, 0])
        parts["range"].append(r_true)
        parts["range_error"].append(m.range - r_true)
        parts["ground_range_error"].append(m.ground_range - r_true)
        parts["height_range_error"].append(m.height_range - r_true)
        parts["bearing_error"].append((m.bearing - b_true + np.pi) % (2 * np.pi) - np.pi)
        parts["range_std"].append(m.range_std)
        parts["source"].append(m.source)
        parts["valid"].append(m.valid)
        parts["bottom_cut"].append(m.cut.bottom)
    if not parts["range"]:
        raise ValueError("geometry check: no labelled Car in the object frames")
    return {k: np.concatenate(v) for k, v in parts.items()}


def geometry_report(object_root: str | Path, params: object | None = None, ground: str = "flat",
                    bins: tuple[float, ...] = REPORT_BINS) -> list[dict[str, float]]:
    """Range and bearing errors of the mono3d geometry on the labelled Cars of real KITTI object frames.

    The labels' own 2-D boxes are the input, so this measures the geometry (camera, ground, car
    height, centre offsets, fusion) without any detector error. One row per range bin (label
    range): ``range_lo``, ``range_hi``, ``n``, ``median_range_error`` [m, measured − label],
    ``median_relative_error`` (signed, error / range) of the detector's range,
    ``median_ground_relative_error`` and ``median_height_relative_error`` of the two ranges before
    fusion (NaN where no car has one), ``median_abs_bearing_error`` [deg]; a last row (``range_lo``
    = NaN) covers all cars. ``params`` defaults to the shipped :class:`Mono3DParams`.
    """
    err = geometry_errors(object_frame_cars(object_root), params, ground)
    rows = []
    edges = [*itertools.pairwise(bins), (float("nan"), float("nan"))]
    for lo, hi in edges:
        sel = err["valid"] & ((err["range"] >= lo) & (err["range"] < hi) if np.isfinite(lo) else True)
        n = int(np.sum(sel))

        def med(a: FloatArray) -> float:
            a = a[np.isfinite(a)]
            return float(np.median(a)) if len(a) else float("nan")

        rows.append({"range_lo": lo, "range_hi": hi, "n": n,
                     "median_range_error": med(err["range_error"][sel]),
                     "median_relative_error": med(err["range_error"][sel] / err["range"][sel]),
                     "median_ground_relative_error": med(err["ground_range_error"][sel] / err["range"][sel]),
                     "median_height_relative_error": med(err["height_range_error"][sel] / err["range"][sel]),
                     "median_abs_bearing_error": med(np.degrees(np.abs(err["bearing_error"][sel])))})
    return rows


def format_report(rows: list[dict[str, float]]) -> str:
    """:func:`geometry_report` as a Markdown table."""
    lines = ["| range bin [m] | n | median range error [m] | median relative error | ground only | height only | "
             "median abs bearing error [deg] |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        label = "all" if not np.isfinite(r["range_lo"]) else f"{r['range_lo']:.0f}-{r['range_hi']:.0f}"
        lines.append(f"| {label} | {r['n']} | {r['median_range_error']:+.2f} | {r['median_relative_error']:+.3f} | "
                     f"{r['median_ground_relative_error']:+.3f} | {r['median_height_relative_error']:+.3f} | "
                     f"{r['median_abs_bearing_error']:.2f} |")
    return "\n".join(lines)
