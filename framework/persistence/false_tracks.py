"""False-detection persistence: false detections linked over time into "false tracks".

PDFMHT's genuity models false positives that *persist* — a mailbox or a hedge the detector
calls a car frame after frame — and assumes they are static in the world. To measure that we:

1. place every false detection (kept by the evaluation filters, unmatched, not matched to ignored
   GT) in world coordinates: the BEV frame of the scene's first frame, reached by chaining the
   inverses of the per-frame ego motions the runner hands to trackers
   (``SequenceInfo.bev_motion(k − 1, k)``);
2. link them frame to frame: the Hungarian method on world distance between the detections of
   frame k − 1 and frame k, pairs farther than a gate (2.0 m per frame, i.e. 20 m/s at 10 Hz)
   forbidden. Only consecutive frames link: a false object missed for one frame becomes two
   tracks, so the survival below is the probability that a false detection *recurs at the next
   frame*, a lower bound on how long a false object lasts;
3. fit a per-frame survival s = P(a false track continues one more frame) by maximum likelihood
   with right censoring: a track of L frames contributes L − 1 continuations and, unless it is
   still alive at the scene's last frame (censored: its end was not observed), one ending, so
   ŝ = Σ(L − 1) / (Σ(L − 1) + #ended). Ignoring the censoring would bias ŝ down;
4. measure speeds of tracks of at least 3 frames: least-squares velocity of the world positions
   against time (less sensitive to box jitter than the end-to-end displacement).

Multi-batch detectors (``sparse_lidar``, ``fusion``) have their batches stacked before matching,
so a second sensor's box on an already-matched car is a false detection (a duplicate) and may start
its own false track; the collector reports how many false detections overlap a scored car.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import cdist
from scipy.stats import rankdata

from framework.persistence.misses import bootstrap_ci

DT = 0.1  #: s between KITTI frames (10 Hz)
GATE = 2.0  #: m per frame: farther pairs never link
MIN_SPEED_FRAMES = 3  #: tracks shorter than this get no speed
STATIC_SPEED = 1.0  #: m/s; "static" false object


def world_from_motions(motions: NDArray) -> NDArray[np.float64]:
    """``(F, 4, 4)`` BEV frame ``first + i`` → BEV frame ``first`` from ``(F − 1, 4, 4)`` per-frame motions.

    ``motions[i]`` maps BEV points of frame ``first + i`` into frame ``first + i + 1`` (what
    ``FrameInputs.ego_from_previous`` carries), so W₀ = I and W_i = W_{i−1} · motions[i − 1]⁻¹.
    """
    motions = np.asarray(motions, np.float64).reshape(-1, 4, 4)
    world = np.empty((len(motions) + 1, 4, 4))
    world[0] = np.eye(4)
    inverse = np.linalg.inv(motions) if len(motions) else motions
    for i in range(len(motions)):
        world[i + 1] = world[i] @ inverse[i]
    return world


def to_world(xy: NDArray, index: NDArray, world: NDArray) -> NDArray[np.float64]:
    """World ``(N, 2)`` positions of BEV points ``xy`` seen at frame ``first + index`` (z taken as 0)."""
    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    points = np.column_stack([xy, np.zeros(len(xy)), np.ones(len(xy))])
    return np.einsum("nij,nj->ni", world[np.asarray(index, np.int64)], points)[:, :2]


def link(frame: NDArray, xy: NDArray, gate: float = GATE) -> NDArray[np.int64]:
    """Track id of every detection: Hungarian on world distance between consecutive frames only.

    Rows may come in any order; ids are 0 .. n_tracks − 1 in order of first appearance.
    """
    frame = np.asarray(frame, np.int64)
    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    track = np.full(len(frame), -1, np.int64)
    order = np.argsort(frame, kind="stable")
    frames, starts = np.unique(frame[order], return_index=True)
    bounds = np.append(starts, len(order))
    next_id = 0
    prev_rows = np.zeros(0, np.int64)
    prev_frame = None
    for i, f in enumerate(frames):
        rows = order[bounds[i]:bounds[i + 1]]
        if prev_frame is not None and f == prev_frame + 1 and len(prev_rows) and len(rows):
            dist = cdist(xy[prev_rows], xy[rows])
            cost = np.where(dist <= gate, dist, 1e6)
            r, c = linear_sum_assignment(cost)
            ok = dist[r, c] <= gate
            track[rows[c[ok]]] = track[prev_rows[r[ok]]]
        new = rows[track[rows] < 0]
        track[new] = np.arange(next_id, next_id + len(new))
        next_id += len(new)
        prev_rows, prev_frame = rows, f
    return track


@dataclass(frozen=True)
class FalseDetections:
    """One scene's false detections, as the collector found them.

    Attributes
    ----------
    frame : ``(N,)`` absolute frame numbers
    xy : ``(N, 2)`` BEV positions in their own frame [m]
    probability : ``(N,)`` detection probability
    motions : ``(end − first − 1, 4, 4)`` per-frame ego motions, ``bev_motion(k − 1, k)`` for k = first + 1 ..
    first, end : the scene's frames, end exclusive
    """

    frame: NDArray[np.int64]
    xy: NDArray[np.float64]
    probability: NDArray[np.float64]
    motions: NDArray[np.float64]
    first: int
    end: int


@dataclass(frozen=True)
class FalseTracks:
    """Per-track summary (one row per false track, pooled over scenes)."""

    length: NDArray[np.int64]
    censored: NDArray[np.bool_]
    speed: NDArray[np.float64]  #: m/s, NaN for tracks shorter than MIN_SPEED_FRAMES
    mean_probability: NDArray[np.float64]
    scene: NDArray[np.int64]


def track_speeds(track: NDArray, frame: NDArray, xy: NDArray, dt: float = DT,
                 min_frames: int = MIN_SPEED_FRAMES) -> NDArray[np.float64]:
    """Least-squares world speed [m/s] of each track (by id), NaN below ``min_frames`` frames.

    Group sums through ``bincount``: v = Σ(t − t̄)(p − p̄) / Σ(t − t̄)² per track and axis.
    """
    track = np.asarray(track, np.int64)
    n = int(track.max()) + 1 if len(track) else 0
    count = np.bincount(track, minlength=n).astype(np.float64)
    t = np.asarray(frame, np.float64) * dt
    safe = np.maximum(count, 1)
    t_mean = np.bincount(track, weights=t, minlength=n) / safe
    dt_ = t - t_mean[track]
    stt = np.bincount(track, weights=dt_ ** 2, minlength=n)
    velocity = np.zeros((n, 2))
    for axis in range(2):
        p = xy[:, axis]
        p_mean = np.bincount(track, weights=p, minlength=n) / safe
        stp = np.bincount(track, weights=dt_ * (p - p_mean[track]), minlength=n)
        with np.errstate(divide="ignore", invalid="ignore"):
            velocity[:, axis] = stp / stt
    speed = np.hypot(velocity[:, 0], velocity[:, 1])
    return np.where(count >= min_frames, speed, np.nan)


def scene_tracks(det: FalseDetections, gate: float = GATE, dt: float = DT
                 ) -> tuple[NDArray[np.int64], NDArray[np.float64], FalseTracks]:
    """Link one scene's false detections: (track id per detection, world positions, track summary)."""
    world = world_from_motions(det.motions)
    xy_world = to_world(det.xy, det.frame - det.first, world)
    track = link(det.frame, xy_world, gate)
    n = int(track.max()) + 1 if len(track) else 0
    length = np.bincount(track, minlength=n).astype(np.int64)
    last = np.full(n, -1, np.int64)
    np.maximum.at(last, track, det.frame)
    mean_p = np.bincount(track, weights=det.probability, minlength=n) / np.maximum(length, 1)
    summary = FalseTracks(length, last == det.end - 1, track_speeds(track, det.frame, xy_world, dt), mean_p,
                          np.zeros(n, np.int64))
    return track, xy_world, summary


def survival_mle(length: NDArray, censored: NDArray, weights: NDArray | None = None) -> NDArray | float:
    """Censoring-aware MLE of the per-frame survival of a geometric track length (module docstring).

    ``weights`` ``(B, n_tracks)`` gives one estimate per row (the bootstrap); without it, a float.
    """
    cont = np.asarray(length, np.float64) - 1.0
    ended = (~np.asarray(censored, bool)).astype(np.float64)
    if weights is None:
        total = cont.sum() + ended.sum()
        return float(cont.sum() / total) if total > 0 else float("nan")
    c, e = weights @ cont, weights @ ended
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(c + e > 0, c / (c + e), np.nan)


def auc(positive: NDArray, negative: NDArray) -> float:
    """Area under the ROC curve of separating ``positive`` from ``negative`` by value (Mann–Whitney, ties ½)."""
    positive, negative = np.asarray(positive, np.float64), np.asarray(negative, np.float64)
    if len(positive) == 0 or len(negative) == 0:
        return float("nan")
    ranks = rankdata(np.concatenate([positive, negative]))
    u = ranks[: len(positive)].sum() - len(positive) * (len(positive) + 1) / 2
    return float(u / (len(positive) * len(negative)))


def length_histogram(length: NDArray, survival: float, max_length: int | None = None) -> dict[str, list]:
    """False-track length frequencies against the geometric law (1 − s)·s^(ℓ−1) at the fitted survival."""
    length = np.asarray(length, np.int64)
    top = int(max_length or (length.max() if len(length) else 1))
    k = np.arange(1, top + 1)
    counts = np.bincount(np.minimum(length, top), minlength=top + 1)[1:]
    s = 0.0 if not np.isfinite(survival) else survival
    return {"length": k.tolist(), "count": counts.tolist(), "fraction": (counts / max(len(length), 1)).tolist(),
            "geometric": ((1 - s) * s ** (k - 1)).tolist()}


def _probability_classes(mean_probability: NDArray) -> dict[str, NDArray[np.bool_]]:
    """Tracks split by their mean detection probability: low-p false tracks are mostly clutter to
    PDFMHT already, while confident ones (p ≥ 0.5) are those its genuity must explain."""
    p = np.asarray(mean_probability)
    return {"p_lt_0.5": p < 0.5, "p_ge_0.5": p >= 0.5}


def analyse_false_detections(scenes: Sequence[FalseDetections], true_probability: NDArray, n_bootstrap: int,
                             rng: np.random.Generator, gate: float = GATE) -> tuple[dict, FalseTracks]:
    """Link every scene, fit the survival, measure speeds and score separation, bootstrap over tracks."""
    tracks, false_p = _link_scenes(scenes, gate)
    true_p = np.asarray(true_probability, np.float64)
    n = len(tracks.length)
    s = survival_mle(tracks.length, tracks.censored)
    has_speed = np.isfinite(tracks.speed)
    speeds = tracks.speed[has_speed]
    boot: dict[str, NDArray] = {}
    # No tracks: zero weights give all-NaN resamples, so every CI key still exists.
    weights = (rng.multinomial(n, np.full(n, 1 / n), size=n_bootstrap).astype(np.float64) if n
               else np.zeros((n_bootstrap, 0)))
    boot["survival"] = survival_mle(tracks.length, tracks.censored, weights)
    w_speed = weights[:, has_speed]
    with np.errstate(divide="ignore", invalid="ignore"):
        boot["static_fraction"] = (w_speed @ (speeds < STATIC_SPEED)) / w_speed.sum(axis=1)
        boot["mean_length"] = (weights @ tracks.length) / weights.sum(axis=1)
    for name, mask in _probability_classes(tracks.mean_probability).items():
        boot[f"survival_{name}"] = survival_mle(tracks.length[mask], tracks.censored[mask], weights[:, mask])
    ci = bootstrap_ci(boot)
    by_probability = {name: {"n_tracks": int(mask.sum()),
                             "survival": survival_mle(tracks.length[mask], tracks.censored[mask])}
                      for name, mask in _probability_classes(tracks.mean_probability).items()}
    stats = {
        "gate_m_per_frame": gate,
        "linking": "Hungarian on world distance, consecutive frames only (a one-frame gap ends a track)",
        "n_false_detections": len(false_p),
        "n_true_detections": len(true_p),
        "n_tracks": n,
        "n_censored": int(tracks.censored.sum()),
        "mean_length": float(tracks.length.mean()) if n else float("nan"),
        "max_length": int(tracks.length.max()) if n else 0,
        "fraction_detections_recurring": float(np.sum(tracks.length[tracks.length > 1]) / max(len(false_p), 1)),
        "survival": s,
        "survival_naive_uncensored": survival_mle(tracks.length, np.zeros(n, bool)),
        "geometric_mean_length": float(1 / (1 - s)) if np.isfinite(s) and s < 1 else float("nan"),
        "survival_by_mean_probability": by_probability,
        "length_histogram": length_histogram(tracks.length, s),
        "speed": _speed_stats(speeds, tracks.length[has_speed]),
        "scores": _score_stats(true_p, false_p, tracks),
        "ci95": ci,
        "n_bootstrap": int(n_bootstrap),
        "bootstrap_unit": "false track, resampled with replacement",
    }
    return stats, tracks


def _link_scenes(scenes: Sequence[FalseDetections], gate: float) -> tuple[FalseTracks, NDArray]:
    """Every scene's false tracks, concatenated (``scene`` numbers them), and every false detection's probability."""
    parts = []
    false_p = []
    for i, det in enumerate(scenes):
        _, _, t = scene_tracks(det, gate)
        parts.append(FalseTracks(t.length, t.censored, t.speed, t.mean_probability, np.full(len(t.length), i)))
        false_p.append(det.probability)
    tracks = FalseTracks(*(np.concatenate([getattr(p, f) for p in parts]) if parts else np.zeros(0)
                           for f in ("length", "censored", "speed", "mean_probability", "scene")))
    tracks = FalseTracks(tracks.length.astype(np.int64), tracks.censored.astype(bool), tracks.speed,
                         tracks.mean_probability, tracks.scene.astype(np.int64))
    return tracks, np.concatenate(false_p) if false_p else np.zeros(0)


def _speed_stats(speeds: NDArray, lengths: NDArray) -> dict:
    """The ``speed`` block of the statistics: the tracks with a speed, ``lengths`` their lengths."""
    by_length = {}
    for min_frames in (3, 5, 10):
        sel = speeds[lengths >= min_frames]
        by_length[str(min_frames)] = {"n_tracks": len(sel),
                                      "median": float(np.median(sel)) if len(sel) else float("nan"),
                                      "static_fraction": float(np.mean(sel < STATIC_SPEED)) if len(sel)
                                      else float("nan")}
    return {
        "min_frames": MIN_SPEED_FRAMES,
        "method": "least-squares world velocity over the track's frames",
        "n_tracks": len(speeds),
        "median": float(np.median(speeds)) if len(speeds) else float("nan"),
        "mean": float(np.mean(speeds)) if len(speeds) else float("nan"),
        "p90": float(np.percentile(speeds, 90)) if len(speeds) else float("nan"),
        "static_threshold": STATIC_SPEED,
        "static_fraction": float(np.mean(speeds < STATIC_SPEED)) if len(speeds) else float("nan"),
        "by_min_length": by_length,
        "noise_note": "a 3-frame least-squares speed has a standard deviation of σ/√0.02 s ≈ 7·σ m/s per "
                      "axis for a position jitter σ [m], so short tracks of static objects can look moving",
        "values": speeds.tolist(),
    }


def _score_stats(true_p: NDArray, false_p: NDArray, tracks: FalseTracks) -> dict:
    """The ``scores`` block: how well the detection probability separates true from false detections."""
    bins = np.linspace(0, 1, 21)
    return {
        "median_true": float(np.median(true_p)) if len(true_p) else float("nan"),
        "median_false": float(np.median(false_p)) if len(false_p) else float("nan"),
        "auc_true_vs_false": auc(true_p, false_p),
        "bins": bins.tolist(),
        "hist_true": np.histogram(true_p, bins)[0].tolist(),
        "hist_false": np.histogram(false_p, bins)[0].tolist(),
        "median_track_mean_probability_by_length": {
            "1": float(np.median(tracks.mean_probability[tracks.length == 1])) if np.any(tracks.length == 1)
            else float("nan"),
            ">=3": float(np.median(tracks.mean_probability[tracks.length >= 3])) if np.any(tracks.length >= 3)
            else float("nan"),
        },
    }
