"""Which camera frame VoxelJones' boxes are in, measured on the real KITTI sweeps (issue 14, item 5).

Why a study: KITTI labels live in the *rectified* camera frame (R0_rect · Tr_velo_to_cam), and
R0_rect turns the BEV plane by ~0.43° (7.4 mrad on 2011_09_26): a detector whose boxes are in the
unrectified frame lands δ·r to the side of its car, 0.3 m at 40 m. That is too little to see on
one car but systematic: the **lateral residual** of matched detections (component perpendicular to
the line of sight, positive counter-clockwise) grows linearly with range r. For each convention we
fit lateral = a + b·r and the slope through the origin b₀ = Σ lat·r / Σ r² (mrad), with standard
errors from a bootstrap over cars (track ids: a car's frames are not independent).

Conventions compared (:func:`detections`):

* ``rectified``: cascade fed R0_rect · Tr_velo_to_cam points, boxes used as they come;
* ``unrectified``: fed Tr_velo_to_cam points (the authors' frame), boxes used as they come;
* ``unrectified+R0``: the same, then the boxes turned by R0_rect (the "geometrically obvious" fix).

Two controls: :func:`label_fit_shift` (no detector: the lateral shift that best fits each label box
to the car's own points, in either point frame — where the labels really are), and the same
residuals for ``persistbench_vj`` (our model, trained with rectified points against rectified
labels). Matching: Cars with x in [3, 51] m, one-to-one, greedily by descending score, centre
distance ≤ 1.5 m (independent of heading, so a front/back flip still measures position).

Run: ``python -m plugins.detectors.voxeljones.convention_study [--json OUT] [--no-fit]``.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from framework.api import CAR, RECT_TO_BEV, Calibration, GroundTruth, wrap_angle
from framework.evaluation.bev_ap import bev_average_precision, frame_from_labels
from framework.geometry.iou import bev_iou_matrix
from framework.kitti.calib import read_calibration
from framework.kitti.labels import read_tracking_labels
from framework.kitti.lidar import read_velodyne, velodyne_path
from framework.lidar.objects import object_paths, read_object_labels
from plugins.detectors.voxeljones.cascade import CODE_DIRECTION_HEADING, OUT_DIR, windows_to_bev
from plugins.detectors.voxeljones.check import (
    HARD_HEIGHT,
    HARD_OCCLUSION,
    HARD_TRUNCATION,
    greedy_match,
    object_frame_indices,
)
from plugins.detectors.voxeljones.detector import VoxelJones, VoxelJonesParams, model_points
from plugins.detectors.voxeljones.table import VIEW, real_object_frames

REPO = Path(__file__).resolve().parents[3]
TRACKING_ROOT = REPO / "data" / "kitti"
OBJECT_ROOT = REPO / "data" / "kitti_object"
VARIANTS = ("rectified", "unrectified", "unrectified+R0")
MATCH_DISTANCE = 1.5
RANGE_BINS = ((3.0, 15.0), (15.0, 25.0), (25.0, 35.0), (35.0, 51.0))


@dataclass
class Frame:
    """One labelled real sweep: labels, raw lidar, calibration and a car key per label row."""

    name: str
    gt: GroundTruth
    lidar: NDArray
    calibration: Calibration
    car_key: NDArray  # (N,) int: the track id (tracking) or a per-frame unique id (object frames)


def tracking_frames(root: Path = TRACKING_ROOT, sequence: int = 0, frames: range | None = None) -> list[Frame]:
    """The real tracking sweeps of ``sequence`` that exist under ``root``, with their labels."""
    calibration = read_calibration(root / "training" / "calib" / f"{sequence:04d}.txt")
    labels = read_tracking_labels(root / "training" / "label_02" / f"{sequence:04d}.txt")
    out = []
    for f in frames if frames is not None else range(len(labels)):
        path = velodyne_path(root, sequence, f)
        if path.is_file() and f in labels:
            out.append(Frame(f"{sequence:04d}/{f:06d}", labels[f], read_velodyne(path), calibration,
                             labels[f].track_id.copy()))
    return out


def object_frames(root: Path = OBJECT_ROOT) -> list[Frame]:
    """Every real KITTI object frame under ``root``, boxes with heights (car keys 1000·frame + row)."""
    out = []
    for gt, inputs, calibration in real_object_frames(root, object_frame_indices(root)):
        _, boxes = read_object_labels(object_paths(root, inputs.frame)["label"])
        gt = GroundTruth(inputs.frame, gt.track_id, gt.category, gt.truncated, gt.occluded, gt.bbox2d, boxes)
        keys = 1000 * inputs.frame + np.arange(len(gt))
        out.append(Frame(f"{inputs.frame:06d}", gt, inputs.lidar, calibration, keys))
    return out


def bev_rotation(calibration: Calibration) -> NDArray:
    """``(3, 3)`` R0_rect expressed in BEV axes (unrectified BEV → rectified BEV)."""
    return RECT_TO_BEV[:3, :3] @ np.asarray(calibration.R0_rect) @ RECT_TO_BEV[:3, :3].T


def r0_yaw(calibration: Calibration) -> float:
    """The BEV-plane turn of R0_rect [rad] (positive counter-clockwise seen from above)."""
    rot = bev_rotation(calibration)
    return float(np.arctan2(rot[1, 0], rot[0, 0]))


def rotate_boxes(bev: NDArray, calibration: Calibration) -> NDArray:
    """Boxes ``(N, 5)`` turned by R0_rect (centres at z = −0.8, about a car's middle; heading from the turned axis)."""
    rot = bev_rotation(calibration)
    centre = np.column_stack([bev[:, 0], bev[:, 1], np.full(len(bev), -0.8)]) @ rot.T
    axis = np.column_stack([np.cos(bev[:, 2]), np.sin(bev[:, 2]), np.zeros(len(bev))]) @ rot.T
    out = bev.copy()
    out[:, 0], out[:, 1], out[:, 2] = centre[:, 0], centre[:, 1], np.arctan2(axis[:, 1], axis[:, 0])
    return out


def detections(frames: list[Frame], variant: str, model: str = "bt630") -> list[dict[str, NDArray]]:
    """Per frame ``bev``, ``score``, ``window`` of ``model`` under ``variant`` (module docstring)."""
    frame_kind = "rectified" if variant == "rectified" else "unrectified"
    det = VoxelJones(VoxelJonesParams(model=model, point_frame=frame_kind))
    out = []
    for fr in frames:
        det.set_calibration(fr.calibration)
        result = det.detect_bev(model_points(fr.lidar, fr.calibration, frame_kind), fr.gt.frame)
        bev = result.boxes.bev.copy()
        if variant == "unrectified+R0":
            bev = rotate_boxes(bev, fr.calibration)
        out.append({"bev": bev, "score": result.score.copy(), "window": result.extras["window"].copy(),
                    "tile": result.extras["tile"].copy()})
    return out


def _cars(fr: Frame) -> NDArray[np.bool_]:
    bev = fr.gt.boxes.bev
    return (fr.gt.category == CAR) & (bev[:, 0] >= VIEW[0]) & (bev[:, 0] <= VIEW[1])


def matches(frames: list[Frame], dets: list[dict[str, NDArray]]) -> dict[str, NDArray]:
    """Matched (label, detection) pairs: label and detection boxes, car key, direction, code-mapping heading."""
    rows: dict[str, list] = {"label": [], "det": [], "car": [], "direction": [], "code_heading": []}
    for fr, d in zip(frames, dets, strict=True):
        cars = np.flatnonzero(_cars(fr))
        gt = fr.gt.boxes.bev[cars]
        used: set[int] = set()
        code = windows_to_bev(d["window"], np.zeros((len(d["window"]), 2)), CODE_DIRECTION_HEADING)[:, 2] \
            if len(d["window"]) else np.zeros(0)
        for k in np.argsort(-d["score"], kind="stable"):
            dist = np.hypot(gt[:, 0] - d["bev"][k, 0], gt[:, 1] - d["bev"][k, 1])
            for g in np.argsort(dist, kind="stable"):
                if dist[g] > MATCH_DISTANCE:
                    break
                if g not in used:
                    used.add(int(g))
                    rows["label"].append(gt[g])
                    rows["det"].append(d["bev"][k])
                    rows["car"].append(fr.car_key[cars[g]])
                    rows["direction"].append(int(d["window"][k, OUT_DIR]))
                    rows["code_heading"].append(code[k])
                    break
    return {k: np.asarray(v, dtype=np.float64).reshape(len(v), -1) if k in ("label", "det") else np.asarray(v)
            for k, v in rows.items()}


def lateral_longitudinal(label: NDArray, det: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """``(range, lateral, longitudinal)`` of detection − label, lateral positive counter-clockwise."""
    r = np.hypot(label[:, 0], label[:, 1])
    ux, uy = label[:, 0] / r, label[:, 1] / r
    ex, ey = det[:, 0] - label[:, 0], det[:, 1] - label[:, 1]
    return r, ey * ux - ex * uy, ex * ux + ey * uy


def range_fit(r: NDArray, lateral: NDArray, car: NDArray, boots: int = 500, seed: int = 0) -> dict[str, float]:
    """lateral = a + b·r and b₀ through the origin, with bootstrap-over-cars standard errors (b, b₀ in mrad)."""
    design = np.column_stack([np.ones_like(r), r])

    def fit(idx: NDArray) -> tuple[float, float, float]:
        (a, b), *_ = np.linalg.lstsq(design[idx], lateral[idx], rcond=None)
        return a, b, float((lateral[idx] * r[idx]).sum() / (r[idx] ** 2).sum())

    full = fit(np.arange(len(r)))
    ids = np.unique(car)
    members = {i: np.flatnonzero(car == i) for i in ids}
    rng = np.random.default_rng(seed)
    samples = np.array([fit(np.concatenate([members[i] for i in rng.choice(ids, len(ids))])) for _ in range(boots)])
    se = samples.std(axis=0) if len(ids) > 1 else np.full(3, np.nan)
    return {"a_m": full[0], "a_se": se[0], "b_mrad": 1000 * full[1], "b_se": 1000 * se[1],
            "b0_mrad": 1000 * full[2], "b0_se": 1000 * se[2]}


def residual_summary(m: dict[str, NDArray]) -> dict[str, Any]:
    """Position and heading residual statistics of :func:`matches`."""
    if not len(m["car"]):
        return {"matches": 0}
    r, lat, lon = lateral_longitudinal(m["label"], m["det"])
    err = wrap_angle(m["det"][:, 2] - m["label"][:, 2])
    mod_pi = wrap_angle(2 * err) / 2
    side = (m["direction"] >= 2)
    code_err = wrap_angle(m["code_heading"] - m["label"][:, 2])
    out: dict[str, Any] = {
        "matches": int(len(r)), "cars": int(len(np.unique(m["car"]))), "mean_range_m": float(r.mean()),
        "lateral_mean_m": float(lat.mean()), "longitudinal_mean_m": float(lon.mean()),
        **range_fit(r, lat, m["car"]),
        "lateral_by_range": [{"range": list(b), "n": int(((r >= b[0]) & (r < b[1])).sum()),
                              "lateral_mean_m": float(lat[(r >= b[0]) & (r < b[1])].mean())
                              if ((r >= b[0]) & (r < b[1])).any() else None} for b in RANGE_BINS],
        "heading_within_0.5_mod_2pi": float(np.mean(np.abs(err) < 0.5)),
        "heading_near_pi": float(np.mean(np.abs(err) > np.pi - 0.5)),
        "heading_near_half_pi": float(np.mean(np.abs(np.abs(err) - np.pi / 2) < 0.5)),
        "heading_mod_pi_mean": float(mod_pi.mean()), "heading_mod_pi_median": float(np.median(mod_pi)),
        "heading_mod_pi_std": float(mod_pi.std()),
        "directions_2_3": int(side.sum()),
        "directions_2_3_within_0.5": int((np.abs(err[side]) < 0.5).sum()),
        "directions_2_3_code_mapping_within_0.5": int((np.abs(code_err[side]) < 0.5).sum()),
    }
    return out


def recall_ap(frames: list[Frame], dets: list[dict[str, NDArray]], check_tiles: NDArray, grid: Any
              ) -> dict[str, float]:
    """Recall of KITTI-hard Cars in the check tiles at IoU 0.5 / 0.7 (as ``detector_check``), BEV AP R40 at both."""
    hard_total = m50 = m70 = 0
    ap_frames = []
    for fr, d in zip(frames, dets, strict=True):
        gt = fr.gt
        ap_frames.append(frame_from_labels(gt, d["bev"], d["score"], VIEW))
        bev = gt.boxes.bev
        tiles = grid.tile_of(bev[:, :2])
        inside = grid.inside(tiles)
        region = np.zeros(len(bev), dtype=bool)
        region[inside] = check_tiles[tiles[inside, 0], tiles[inside, 1]]
        hard = ((gt.category == CAR) & (gt.truncated <= HARD_TRUNCATION) & (gt.occluded <= HARD_OCCLUSION)
                & (gt.bbox2d[:, 3] - gt.bbox2d[:, 1] >= HARD_HEIGHT) & region)
        order = np.argsort(-d["score"], kind="stable")
        iou = bev_iou_matrix(d["bev"][order], bev[hard]) if len(order) and hard.any() else np.zeros((len(order), 0))
        hard_total += int(hard.sum())
        m50 += len(greedy_match(iou, 0.5))
        m70 += len(greedy_match(iou, 0.7))
    out: dict[str, float] = {"hard_cars": hard_total, "recall_iou50": m50 / max(hard_total, 1),
                             "recall_iou70": m70 / max(hard_total, 1)}
    for iou_threshold in (0.5, 0.7):
        ap = bev_average_precision(ap_frames, iou_threshold)
        for level in ("easy", "moderate", "hard"):
            out[f"ap{int(100 * iou_threshold)}_{level}"] = 100 * ap[level]
    return out


def label_fit_shift(frames: list[Frame], point_frame: str, step: int = 3, span: float = 0.6,
                    resolution: float = 0.02) -> dict[str, Any]:
    """No detector: the lateral shift that best fits each label box to its car's points, fitted against range.

    For every ``step``-th frame and each Car with occlusion ≤ 1 and x in [3, 51] m, the points of
    ``point_frame`` between 0.3 m above the box bottom and its top, within 0.8 m of its footprint,
    are scored against the footprint shifted by (lateral, radial) on a ``resolution`` grid of
    ±``span``: the cost is the mean point-to-outline distance, capped at 0.3 m (points lie on the
    visible faces). Cars with fewer than 40 such points are skipped. Labels in this point frame
    need no shift; in the other frame they need −δ·r.
    """
    shifts = np.arange(-span, span + resolution / 2, resolution)
    rows = []
    for fr in frames[::step]:
        pts = model_points(fr.lidar, fr.calibration, point_frame)
        gt = fr.gt
        for k in np.flatnonzero(_cars(fr) & (gt.occluded <= 1)):
            x, y, h, hl, hw = gt.boxes.bev[k]
            c, s = np.cos(h), np.sin(h)
            zc, hh = gt.boxes.z[k], gt.boxes.half_height[k]
            d = pts[:, :2] - (x, y)
            u, v = d[:, 0] * c + d[:, 1] * s, d[:, 1] * c - d[:, 0] * s
            near = ((pts[:, 2] > zc - hh + 0.3) & (pts[:, 2] < zc + hh) & (np.abs(u) < hl + 0.8)
                    & (np.abs(v) < hw + 0.8))
            if near.sum() < 40:
                continue
            p = pts[near, :2]
            r = np.hypot(x, y)
            ux, uy = x / r, y / r
            best = (np.inf, 0.0)
            for lat in shifts:
                for rad in shifts:
                    dd = p - (x + rad * ux - lat * uy, y + rad * uy + lat * ux)
                    qu = np.abs(dd[:, 0] * c + dd[:, 1] * s) - hl
                    qv = np.abs(dd[:, 1] * c - dd[:, 0] * s) - hw
                    dist = np.abs(np.hypot(np.maximum(qu, 0), np.maximum(qv, 0)) + np.minimum(np.maximum(qu, qv), 0))
                    cost = float(np.minimum(dist, 0.3).mean())
                    if cost < best[0]:
                        best = (cost, float(lat))
            rows.append((fr.car_key[k], r, best[1]))
    if not rows:
        return {"cars": 0}
    arr = np.asarray(rows, dtype=np.float64)
    return {"boxes": len(arr), "cars": int(len(np.unique(arr[:, 0]))), "shift_mean_m": float(arr[:, 2].mean()),
            **range_fit(arr[:, 1], arr[:, 2], arr[:, 0], boots=300)}


def study(with_fit: bool = True) -> dict[str, Any]:
    """Every number of the study (module docstring) for the 154 tracking sweeps of scene 0 and the object frames."""
    sets = {"tracking scene 0": tracking_frames(), "object frames": object_frames()}
    probe = VoxelJones(VoxelJonesParams())
    report: dict[str, Any] = {"r0_yaw_mrad": {}, "bt630": {}, "persistbench_vj": {}, "label_fit": {}}
    for name, frames in sets.items():
        report["r0_yaw_mrad"][name] = sorted({round(1000 * r0_yaw(f.calibration), 3) for f in frames})
        for model, key in (("bt630", "bt630"), (str(REPO / "data" / "voxeljones" / "persistbench_vj.npz"),
                                                  "persistbench_vj")):
            for variant in VARIANTS:
                dets = detections(frames, variant, model)
                report[key][f"{name} / {variant}"] = {**residual_summary(matches(frames, dets)),
                                                      **recall_ap(frames, dets, probe.check_tiles, probe.grid)}
        if with_fit:
            for point_frame in ("rectified", "unrectified"):
                report["label_fit"][f"{name} / {point_frame}"] = label_fit_shift(frames, point_frame,
                                                                                 3 if "tracking" in name else 1)
    return report


def _print(report: dict[str, Any]) -> None:
    print("R0_rect yaw [mrad]:", report["r0_yaw_mrad"])
    for key in ("bt630", "persistbench_vj"):
        print(f"\n{key}: lateral residual (m), fit lateral = a + b·r, b0 through origin (mrad); heading; recall/AP")
        for name, s in report[key].items():
            if not s.get("matches"):
                print(f"  {name}: no matches")
                continue
            print(f"  {name:40s} n={s['matches']:3d} cars={s['cars']:2d} lat {s['lateral_mean_m']:+.3f} "
                  f"lon {s['longitudinal_mean_m']:+.3f} a={s['a_m']:+.3f}±{s['a_se']:.3f} "
                  f"b={s['b_mrad']:+.2f}±{s['b_se']:.2f} b0={s['b0_mrad']:+.2f}±{s['b0_se']:.2f}")
            bins = " ".join(f"[{b['range'][0]:.0f},{b['range'][1]:.0f}) n={b['n']} "
                            + (f"{b['lateral_mean_m']:+.3f}" if b["lateral_mean_m"] is not None else "-")
                            for b in s["lateral_by_range"])
            print(f"      by range: {bins}")
            print(f"      heading: |err|<0.5 {s['heading_within_0.5_mod_2pi']:.3f}, near π {s['heading_near_pi']:.3f}, "
                  f"near ±π/2 {s['heading_near_half_pi']:.3f}; mod π mean {s['heading_mod_pi_mean']:+.4f} "
                  f"median {s['heading_mod_pi_median']:+.4f} std {s['heading_mod_pi_std']:.4f}; directions 2/3: "
                  f"{s['directions_2_3']} matched, derived mapping right {s['directions_2_3_within_0.5']}, code "
                  f"mapping right {s['directions_2_3_code_mapping_within_0.5']}")
            print(f"      hard cars {s['hard_cars']}: recall IoU0.5 {s['recall_iou50']:.3f} IoU0.7 "
                  f"{s['recall_iou70']:.3f}; AP50 e/m/h {s['ap50_easy']:.1f}/{s['ap50_moderate']:.1f}/"
                  f"{s['ap50_hard']:.1f}; AP70 {s['ap70_easy']:.1f}/{s['ap70_moderate']:.1f}/{s['ap70_hard']:.1f}")
    if report["label_fit"]:
        print("\nlabel boxes fitted to their own points (no detector): lateral shift needed")
        for name, s in report["label_fit"].items():
            print(f"  {name:40s} boxes={s['boxes']} cars={s['cars']} mean {s['shift_mean_m']:+.3f} "
                  f"a={s['a_m']:+.3f}±{s['a_se']:.3f} b={s['b_mrad']:+.2f}±{s['b_se']:.2f} "
                  f"b0={s['b0_mrad']:+.2f}±{s['b0_se']:.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--no-fit", action="store_true", help="skip the (slower) label-to-points fit")
    args = parser.parse_args()
    report = study(with_fit=not args.no_fit)
    _print(report)
    if args.json is not None:
        args.json.write_text(json.dumps(report, indent=1, default=float))


if __name__ == "__main__":
    main()
