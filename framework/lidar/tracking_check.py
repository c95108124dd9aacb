"""Simulated versus real KITTI *tracking* sweeps of sequence 0000 (the tracking part of ``mode=lidar_check``).

The embedded tree holds the real sweeps of all 154 frames of sequence 0000 (front half only). Every
frame is simulated from the same labels, calibration and ego poses, both sweeps are measured by
:class:`framework.lidar.tracking_stats.TrackingMeasurer` (cropped to the azimuth window both cover),
and the numbers are compared three times: over all frames, over the **tuning** frames 0–76 and over
the **held-out** frames 77–153. The simulator may be tuned on the tuning frames and the object
frames only, so the held-out numbers are the honest ones and they alone decide ``passed``.

Statistics (``real`` and ``simulated`` are means per frame unless stated; ``n`` counts what was
averaged: frames, vehicle sightings or check tiles):

* points per sweep, per ring group of four lasers, per range bin, ground fraction: the definitions
  of :func:`framework.lidar.validation.sweep_statistics`;
* points per labelled vehicle (Car, Van, Truck) in distance bins (:data:`VEHICLE_BINS`), and the
  fraction of vehicle sightings with at least 10 / 50 points;
* ground elevation under each vehicle's centre from each sweep's own ground fit: mean difference
  (bias) and median absolute difference;
* PDFMHT's lidar occlusion image (pixels with a return; mean pixel range of the upper and of the
  lower rings, :data:`IMAGE_RING_BLOCKS`) and tile visibility (mean over check tiles, mean
  |Δ visibility| per tile, fraction of tiles whose visible/occluded call, v > :data:`VISIBLE_CALL`,
  agrees);
* sparse-lidar segmenter: false segments and vehicle segments per frame;
* VoxelJones: BEV AP (KITTI moderate, R40, the detector table's region,
  :data:`framework.lidar.tracking_stats.VOXELJONES_VIEW`) at IoU 0.5 and 0.7
  and false positives per frame. The tuning frames hold no moderate-level Car (the early vehicles of
  sequence 0000 are Vans, which KITTI's car AP treats as don't care), so their AP rows say "no data".

A split without data for a statistic reports it as not tested (``passed``, tolerance "(no data)");
``passed`` of the whole check needs at least one held-out frame.

Tolerances are module constants, each with its reason. Kinds: ``ratio`` (simulated/real within
±tol), ``difference`` (simulated − real within ±tol), ``at most`` / ``at least`` (for agreement
statistics, whose ``real`` value is the real sweep compared with itself: 0 difference, 1 agreement).
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from framework.evaluation.bev_ap import bev_average_precision
from framework.io import atomic_write_text
from framework.lidar.simulator import SimulatorParams
from framework.lidar.tracking_stats import (
    SEQUENCE,
    FrameMeasurement,
    Measured,
    SweepProvider,
    TrackingMeasurer,
    frames_with_real_sweeps,
    measure_frames,
    real_sweeps,
    simulated_sweeps,
)
from framework.lidar.validation import BIN_TOLERANCES, COUNT_TOLERANCE, GROUND_TOLERANCE

#: Frames of sequence 0000, and the split: the simulator may be tuned on TUNING_FRAMES only.
TRACKING_FRAMES = range(154)
TUNING_FRAMES = range(0, 77)
HELD_OUT_FRAMES = range(77, 154)
#: Frames drawn real beside simulated (one tuning, two held-out).
PICTURE_FRAMES = (20, 90, 140)
#: Distance bins [m] of the points-per-vehicle statistic.
VEHICLE_BINS = (0.0, 10.0, 20.0, 40.0, 80.0)
#: Thresholds of the "vehicles with at least N points" fractions.
VEHICLE_MIN_POINTS = (10, 50)
#: A tile is called visible when its visibility exceeds this (PDFMHT's visibilities span 0.05..1,
#: an unclear tile gets 0.3; 0.5 is the middle of a tile that is seen or not).
VISIBLE_CALL = 0.5
#: Ring blocks of the occlusion-image range statistic: the upper lasers run near the horizon and end on
#: obstacles (cars, facades, trees: what hides check tiles), the lower ones end on the road.
IMAGE_RING_BLOCKS = {"rings 0-15": slice(0, 16), "rings 16-54": slice(16, 55)}

# --- tolerances (kind, value) and why --------------------------------------------------------------
#: Points per labelled vehicle per distance bin, relative: as in the object-frame check
#: (``validation.CAR_AT_20M_TOLERANCE``), the real paint of each car is unknown and the simulator
#: draws one, and in a tracking sequence the same few cars fill a bin frame after frame, so a single
#: dark car moves a bin by tens of percent however many frames are pooled.
VEHICLE_POINTS_TOLERANCE = 0.40
#: The 40–80 m bin, relative: a handful of sightings whose returns sit at the detection limit
#: (the ``detect_range`` cut-off), so it is as seed-dependent as the object check's 40–80 m bin (±60 %).
VEHICLE_FAR_TOLERANCE = 0.60
#: Fraction of vehicle sightings with ≥ 10 / ≥ 50 points, absolute: a ±40 % count error moves only the
#: vehicles near the threshold across it; 0.15 allows the error of a couple of the ~10–20 distinct
#: cars per split without hiding a systematic loss of far or occluded cars.
VEHICLE_FRACTION_TOLERANCE = 0.15
#: Ground under vehicles, mean difference [m]: KITTI label boxes are placed on the road to ~5–10 cm
#: and the simulated road follows the label bottoms, so a bias beyond 10 cm is the simulated ground
#: (or the fit on it) being wrong, not the labels.
GROUND_BIAS_TOLERANCE = 0.10
#: Ground under vehicles, median |difference| [m]: the ground fit's inlier band is ±0.15 m, planes
#: closer than that are indistinguishable to the fit.
GROUND_ABS_TOLERANCE = 0.15
#: Occlusion image pixels with a return, relative: nearly every relevant beam of a street scene
#: returns (real ~95–99 %); ±10 % flags beams the simulator loses or invents in bulk.
IMAGE_FILLED_TOLERANCE = 0.10
#: Mean occlusion-image pixel range, relative: the range a beam reaches is what the visibility
#: compares with each tile's distance; the far background (facades, trees) is invented by the
#: simulator, so the range bins' ±25 % applies.
IMAGE_RANGE_TOLERANCE = 0.25
#: Mean tile visibility over the check tiles, relative: visibility multiplies PDFMHT's negative
#: information (o ← o·(1 − v)); ±15 % keeps the tracker's occupancy decay per frame within a few percent.
VISIBILITY_MEAN_TOLERANCE = 0.15
#: Mean |Δ visibility| per check tile, at most: the static world behind the labelled cars is invented,
#: so tiles shadowed by unlabelled clutter must disagree; 0.15 is half the unclear value (0.3).
VISIBILITY_ABS_TOLERANCE = 0.15
#: Visible/occluded call agreement, at least: the labelled cars' shadows (known to the simulator)
#: must agree; 15 % of tiles are left to invented clutter.
VISIBILITY_AGREE_TOLERANCE = 0.85
#: Sparse-lidar false segments per frame, relative: they come from unlabelled clutter (walls, poles,
#: bushes) whose layout the simulator draws at random with a tuned density, so only the rate is
#: expected to agree, loosely.
FALSE_SEGMENT_TOLERANCE = 0.50
#: Sparse-lidar segments on labelled vehicles per frame, relative: driven by the points on vehicles
#: (same reason and value as :data:`VEHICLE_POINTS_TOLERANCE`).
VEHICLE_SEGMENT_TOLERANCE = 0.40
#: VoxelJones BEV AP, absolute: the ~10–20 distinct cars per split make one car's detection worth
#: several AP points; 0.15 is the gap between BT630's easy and hard on KITTI (paper Table I).
AP_TOLERANCE = 0.15
#: VoxelJones false positives per frame (probability > the tracker's reporting threshold), absolute:
#: PDFMHT models clutter as a per-frame rate; half a false positive per frame changes it markedly.
FP_TOLERANCE = 0.5


@dataclass(frozen=True)
class Tolerance:
    """How one statistic is judged: ``kind`` ∈ ratio, difference, at most, at least."""

    kind: str
    value: float

    def text(self) -> str:
        """Human-readable tolerance."""
        if self.kind == "ratio":
            return f"±{self.value:.0%}"
        if self.kind == "difference":
            return f"±{self.value:g} abs"
        return f"{'≤' if self.kind == 'at most' else '≥'} {self.value:g}"

    def passes(self, real: float, simulated: float) -> bool:
        """Is ``simulated`` within tolerance of ``real``?"""
        if not (np.isfinite(real) and np.isfinite(simulated)):
            return False
        if self.kind == "ratio":
            if real == 0:
                return simulated == 0
            return abs(simulated / real - 1.0) <= self.value + 1e-12
        if self.kind == "difference":
            return abs(simulated - real) <= self.value + 1e-12
        if self.kind == "at most":
            return simulated <= self.value + 1e-12
        return simulated >= self.value - 1e-12


def _row(name: str, split: str, n: int, real: float, sim: float, tol: Tolerance) -> dict:
    if tol.kind in ("at most", "at least"):
        ratio = np.nan  # an agreement statistic: its real value is a reference (0 or 1), not a measurement
    else:
        ratio = sim / real if real else (1.0 if sim == real else np.inf)
    passed = True if n == 0 else tol.passes(real, sim)  # nothing to compare in this split: not tested
    return {"statistic": name, "frames": split, "n": int(n), "real": float(real), "simulated": float(sim),
            "ratio": float(ratio), "difference": float(sim - real),
            "tolerance": tol.text() + (" (no data)" if n == 0 else ""), "passed": bool(passed)}


def _sweep_rows(m: Measured, frames: list[int], split: str) -> list[dict]:
    keys = [k for k in m.real[frames[0]].sweep if not k.startswith(("false segments", "vehicle segments",
                                                                    "voxeljones"))]
    rows = []
    for key in keys:
        r = float(np.mean([m.real[f].sweep[key] for f in frames]))
        s = float(np.mean([m.simulated[f].sweep[key] for f in frames]))
        tol = (Tolerance("ratio", GROUND_TOLERANCE) if key == "ground fraction"
               else Tolerance("ratio", BIN_TOLERANCES.get(key, COUNT_TOLERANCE)))
        rows.append(_row(key + ("" if key == "ground fraction" else " (per frame)"), split, len(frames), r, s, tol))
    return rows


def _tracks(n: int) -> str:
    return f"{n} track" + ("" if n == 1 else "s")


def _vehicle_rows(v: pd.DataFrame, split: str) -> list[dict]:
    rows = []
    for lo, hi in itertools.pairwise(VEHICLE_BINS):
        sel = v[(v.distance >= lo) & (v.distance < hi)]
        tol = VEHICLE_FAR_TOLERANCE if lo >= 40 else VEHICLE_POINTS_TOLERANCE
        n = len(sel)
        rows.append(_row(f"points per vehicle at {lo:.0f}-{hi:.0f} m ({_tracks(sel.track.nunique())})", split, n,
                         float(sel.points_real.mean()) if n else np.nan,
                         float(sel.points_sim.mean()) if n else np.nan, Tolerance("ratio", tol)))
    n = len(v)
    for k in VEHICLE_MIN_POINTS:
        rows.append(_row(f"fraction of vehicles with >= {k} points", split, n,
                         float((v.points_real >= k).mean()) if n else np.nan,
                         float((v.points_sim >= k).mean()) if n else np.nan,
                         Tolerance("difference", VEHICLE_FRACTION_TOLERANCE)))
    g = v[np.isfinite(v.ground_real) & np.isfinite(v.ground_sim)]
    n = len(g)
    rows.append(_row("ground under vehicles, mean elevation [m]", split, n,
                     float(g.ground_real.mean()) if n else np.nan, float(g.ground_sim.mean()) if n else np.nan,
                     Tolerance("difference", GROUND_BIAS_TOLERANCE)))
    rows.append(_row("ground under vehicles, median |sim - real| [m]", split, n, 0.0,
                     float(np.median(np.abs(g.ground_sim - g.ground_real))) if n else np.nan,
                     Tolerance("at most", GROUND_ABS_TOLERANCE)))
    return rows


def _tile_rows(m: Measured, frames: list[int], split: str) -> list[dict]:
    filled_r, filled_s = [], []
    ranges: dict[tuple[str, str], list[float]] = {}
    vis_r, vis_s, vis_abs, vis_agree, n_tiles = [], [], [], [], 0
    for f in frames:
        r, s = m.real[f], m.simulated[f]
        filled_r.append(float((r.image > 0).mean()))
        filled_s.append(float((s.image > 0).mean()))
        for block, rings in IMAGE_RING_BLOCKS.items():
            for source, image in (("real", r.image[rings]), ("sim", s.image[rings])):
                ranges.setdefault((block, source), []).append(float(image[image > 0].mean()) if (image > 0).any()
                                                              else 0.0)
        check = (r.visibility > 0) | (s.visibility > 0)  # the check tiles (visibility ≥ 0.05 there)
        n_tiles += int(check.sum())
        vr, vs = r.visibility[check], s.visibility[check]
        vis_r.append(float(vr.mean()))
        vis_s.append(float(vs.mean()))
        vis_abs.append(float(np.abs(vs - vr).mean()))
        vis_agree.append(float(((vr > VISIBLE_CALL) == (vs > VISIBLE_CALL)).mean()))
    n = len(frames)
    return [
        _row("occlusion image: pixels with a return", split, n, np.mean(filled_r), np.mean(filled_s),
             Tolerance("ratio", IMAGE_FILLED_TOLERANCE)),
        *(_row(f"occlusion image: mean pixel range, {block} [m]", split, n, np.mean(ranges[block, "real"]),
               np.mean(ranges[block, "sim"]), Tolerance("ratio", IMAGE_RANGE_TOLERANCE))
          for block in IMAGE_RING_BLOCKS),
        _row("tile visibility: mean over check tiles", split, n_tiles, np.mean(vis_r), np.mean(vis_s),
             Tolerance("ratio", VISIBILITY_MEAN_TOLERANCE)),
        _row("tile visibility: mean |sim - real| per tile", split, n_tiles, 0.0, np.mean(vis_abs),
             Tolerance("at most", VISIBILITY_ABS_TOLERANCE)),
        _row(f"tile visibility: visible call (v > {VISIBLE_CALL}) agrees", split, n_tiles, 1.0, np.mean(vis_agree),
             Tolerance("at least", VISIBILITY_AGREE_TOLERANCE)),
    ]


def _detector_rows(m: Measured, frames: list[int], split: str) -> list[dict]:
    n = len(frames)

    def mean(source: dict[int, FrameMeasurement], key: str) -> float:
        return float(np.mean([source[f].sweep[key] for f in frames]))

    rows = [
        _row("sparse lidar: false segments per frame", split, n, mean(m.real, "false segments"),
             mean(m.simulated, "false segments"), Tolerance("ratio", FALSE_SEGMENT_TOLERANCE)),
        _row("sparse lidar: vehicle segments per frame", split, n, mean(m.real, "vehicle segments"),
             mean(m.simulated, "vehicle segments"), Tolerance("ratio", VEHICLE_SEGMENT_TOLERANCE)),
    ]
    for iou in (0.5, 0.7):
        ap_r = bev_average_precision([m.real[f].ap_frame for f in frames], iou)
        ap_s = bev_average_precision([m.simulated[f].ap_frame for f in frames], iou)
        n_gt = ap_r["n_gt"]["moderate"]
        rows.append(_row(f"voxeljones BEV AP moderate, IoU {iou}", split, n_gt,
                         ap_r["moderate"] if n_gt else np.nan, ap_s["moderate"] if n_gt else np.nan,
                         Tolerance("difference", AP_TOLERANCE)))
    rows.append(_row("voxeljones false positives per frame", split, n, mean(m.real, "voxeljones false positives"),
                     mean(m.simulated, "voxeljones false positives"), Tolerance("difference", FP_TOLERANCE)))
    return rows


def summarise(m: Measured) -> pd.DataFrame:
    """The comparison table: every statistic for all frames, the tuning and the held-out frames."""
    rows = []
    for split, subset in (("held-out", HELD_OUT_FRAMES), ("tuning", TUNING_FRAMES), ("all", None)):
        frames = [f for f in m.frames if subset is None or f in subset]
        if not frames:
            continue
        vehicles = m.vehicles[m.vehicles.frame.isin(frames)]
        rows += _sweep_rows(m, frames, split) + _vehicle_rows(vehicles, split)
        rows += _tile_rows(m, frames, split) + _detector_rows(m, frames, split)
    return pd.DataFrame(rows)


def compare_tracking(root: str | Path, params: SimulatorParams | None = None,
                     frames: range | list[int] = TRACKING_FRAMES, real: SweepProvider | None = None,
                     simulated: SweepProvider | None = None, cache_dir: str | Path | None = None,
                     measurer: TrackingMeasurer | None = None) -> tuple[pd.DataFrame, Measured]:
    """The comparison table and the measurements, with injectable sweep providers.

    ``real`` defaults to the real sweeps under ``root`` (frames without one are skipped),
    ``simulated`` to the simulator (through the cache at ``cache_dir`` if given).
    """
    params = params or SimulatorParams()
    if real is None:
        frames = frames_with_real_sweeps(root, frames)
        real = real_sweeps(root)
    simulated = simulated or simulated_sweeps(root, params, cache_dir)
    measurer = measurer or TrackingMeasurer(root, params)
    measured = measure_frames(measurer, [int(f) for f in frames], real, simulated)
    if not measured.frames:
        return pd.DataFrame(columns=["statistic", "frames", "n", "real", "simulated", "ratio", "difference",
                                     "tolerance", "passed"]), measured
    return summarise(measured), measured


def held_out_passed(table: pd.DataFrame) -> bool:
    """True when every held-out statistic is within tolerance (False without held-out frames)."""
    held = table[table["frames"] == "held-out"]
    return bool(len(held)) and bool(held["passed"].all())


def _fmt(x: float, decimals: int | None = None) -> str:
    if not np.isfinite(x):
        return "–" if np.isnan(x) else "inf"
    if decimals is not None:
        return f"{x:.{decimals}f}"
    return f"{x:.0f}" if abs(x) >= 100 else f"{x:.3g}"


def markdown_table(table: pd.DataFrame) -> str:
    """One split of the table as Markdown."""
    lines = ["| statistic | n | real | simulated | ratio | difference | tolerance | passed |",
             "|---|---:|---:|---:|---:|---:|---|---|"]
    for row in table.itertuples(index=False):
        name = row.statistic.replace("|", "\\|")  # |Δ| in a name must not end the cell
        lines.append(f"| {name} | {row.n} | {_fmt(row.real)} | {_fmt(row.simulated)} | {_fmt(row.ratio, 2)} | "
                     f"{_fmt(row.difference)} | {row.tolerance} | {'yes' if row.passed else '**NO**'} |")
    return "\n".join(lines) + "\n"


def write_pictures(out_dir: Path, measurer: TrackingMeasurer, frames: list[int],
                   real: SweepProvider, simulated: SweepProvider) -> list[Path]:
    """Real beside simulated (BEV with label boxes, range image) for ``frames``."""
    from framework.ground_truth import DONTCARE
    from framework.lidar.render import render_pair

    paths = []
    for frame in frames:
        gt = measurer.frame_labels(frame).gt
        boxes = gt.boxes.take(np.flatnonzero(gt.category != DONTCARE))
        paths += render_pair(measurer.crop(real(frame)), measurer.crop(simulated(frame)), measurer.sensor,
                             out_dir / f"tracking_{SEQUENCE:04d}_{frame:06d}", boxes=boxes,
                             calibration=measurer.calibration,
                             titles=(f"real KITTI sweep, sequence {SEQUENCE:04d} frame {frame}",
                                     f"simulated [STAND-IN], sequence {SEQUENCE:04d} frame {frame}"))
    return paths


def tracking_check(root: str | Path, out_dir: str | Path, params: SimulatorParams | None = None,
                   frames: range | list[int] = TRACKING_FRAMES, real: SweepProvider | None = None,
                   simulated: SweepProvider | None = None, cache_dir: str | Path | None = None,
                   pictures: tuple[int, ...] = PICTURE_FRAMES) -> tuple[pd.DataFrame, bool]:
    """Compare simulated with real sweeps of sequence 0000; write ``tracking_check.md``/``.csv`` and pictures.

    Returns
    -------
    (table, passed)
        ``passed`` is False when any held-out statistic is out of tolerance (or no held-out frame
        was checked).
    """
    start = time.perf_counter()
    params = params or SimulatorParams()
    out_dir = Path(out_dir)
    if real is None:
        frames = frames_with_real_sweeps(root, frames)
        real = real_sweeps(root)
    simulated = simulated or simulated_sweeps(root, params, cache_dir)
    measurer = TrackingMeasurer(root, params)
    table, measured = compare_tracking(root, params, frames, real, simulated, measurer=measurer)
    passed = held_out_passed(table)
    checked = measured.frames
    picture_frames = [f for f in pictures if f in checked]
    write_pictures(out_dir, measurer, picture_frames, real, simulated)
    atomic_write_text(out_dir / "tracking_check.csv", table.to_csv(index=False))
    per_frame = pd.DataFrame([{"frame": f, "source": src, **getattr(measured, src)[f].sweep}
                              for f in checked for src in ("real", "simulated")])
    atomic_write_text(out_dir / "tracking_check_frames.csv", per_frame.to_csv(index=False))
    atomic_write_text(out_dir / "tracking_check_vehicles.csv", measured.vehicles.to_csv(index=False))
    failing = table[(table["frames"] == "held-out") & ~table["passed"]]
    held = [f for f in checked if f in HELD_OUT_FRAMES]
    tuning = [f for f in checked if f in TUNING_FRAMES]
    text = [f"# Lidar simulator vs real KITTI tracking sweeps, sequence {SEQUENCE:04d}", "",
            f"Simulator settings hash `{params.settings_hash()}` (version {params.version}); both sweeps cropped to "
            f"|azimuth| ≤ {measurer.sensor.azimuth_half_fov_deg:g}° (the window both cover). Frames checked: "
            f"{len(checked)} ({len(tuning)} tuning of {TUNING_FRAMES.start}–{TUNING_FRAMES.stop - 1}, {len(held)} "
            f"held-out of {HELD_OUT_FRAMES.start}–{HELD_OUT_FRAMES.stop - 1}). The simulator may be tuned on the "
            "tuning frames only; the held-out frames decide the verdict.", "",
            f"**{'PASSED' if passed else 'FAILED'}** (held-out frames). "
            + (f"Out of tolerance: {', '.join(failing['statistic'])}." if len(failing) else ""), "",
            "Columns: `real`, `simulated` are means per frame (per vehicle sighting for the vehicle rows, "
            "per check tile over frames for visibility); `n` counts frames, vehicle sightings, check tiles or "
            "counted cars (AP); agreement rows compare the real sweep with itself in `real` (0 difference, "
            "1 agreement). Definitions and the reason for each tolerance: `framework/lidar/tracking_check.py`.", ""]
    for split, title in (("held-out", "Held-out frames (the verdict)"), ("tuning", "Tuning frames"),
                         ("all", "All frames")):
        part = table[table["frames"] == split]
        if len(part):
            text += [f"## {title}", "", markdown_table(part), ""]
    text += ["Pictures (real left, simulated right): "
             + ", ".join(f"`tracking_{SEQUENCE:04d}_{f:06d}_{{bev,range}}.png`" for f in picture_frames), "",
             f"Run time {time.perf_counter() - start:.0f} s. Per-frame values: `tracking_check_frames.csv`, "
             "per vehicle sighting: `tracking_check_vehicles.csv`.", ""]
    atomic_write_text(out_dir / "tracking_check.md", "\n".join(text))
    return table, passed
