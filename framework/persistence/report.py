"""The persistence analysis end to end: collect → misses + false tracks → fitted PDFMHT constants.

Entry point :func:`analyse_persistence` (``python run.py mode=persistence detector=<name>``). It
writes into ``out_dir``, each file atomically:

* ``stats.json`` — every number (non-finite values as ``null``);
* ``fitted.yaml`` — the three PDFMHT constants the data imply, plus a ``source:`` mapping
  (``tracker.calibration=<path>`` loads the three keys, :func:`load_fitted`, and ignores the rest);
* ``summary.md`` — the answer to "are misses more persistent than independent ones?";
* ``persistence.png`` — miss streaks and false-track lengths against their geometric laws, false-track
  speeds, and detection probabilities of true against false detections.

Mapping to PDFMHT's detectability: PDFMHT predicts d ← d·(1 − a) + d*·a each frame, a two-state chain
with P(D | U) = d*·a and P(D | D) = 1 − a + d*·a. Equating these with the fitted P(hit | miss) = p01
and P(hit | hit) = p11 gives a = 1 − p11 + p01 and d* = p01 / a (the chain's steady state). PDFMHT
multiplies d by a separate visibility term, while the fitted chain is over *scored* objects, some
of them partly occluded, so it also absorbs occlusion-driven misses: the fitted d* is a lower bound
of the detectability of an unoccluded car, and a is the rate at which either cause comes and goes.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import yaml

from framework.io import atomic_save, atomic_write_json, atomic_write_text
from framework.persistence.collect import Collected, collect
from framework.persistence.false_tracks import FalseDetections, analyse_false_detections
from framework.persistence.misses import analyse_misses, build_segments
from framework.plugins import Registry
from framework.runner import RunSettings

#: The PDFMHT keys of ``fitted.yaml`` and the ranges they are clipped to. a = 0.01 keeps some
#: memory-less mixing, a = 1 is "no memory" (PDFMHT's own w/o-detectability value is 0.9999);
#: d* below 0.5 would have PDFMHT expect most cars to be missed, d* = 1 would make one miss end a
#: track's detectability argument; a survival of 1 would keep false objects for ever.
FITTED_RANGES: dict[str, tuple[float, float]] = {
    "detectability_timestep_ratio": (0.01, 1.0),
    "detectability_steady_state": (0.5, 0.9999),
    "false_survival": (0.0, 0.9999),
}
#: Used when a fit is undefined (no scored cars, no false detections): PDFMHT's own detectability
#: defaults, and no false-object persistence. ``source.fallback`` lists the keys that took them.
FALLBACK: dict[str, float] = {"detectability_timestep_ratio": 0.75, "detectability_steady_state": 0.99,
                              "false_survival": 0.0}
_SEED_MISSES, _SEED_PERMUTATION, _SEED_FALSE = 1, 2, 3


def _finite_or_none(value: Any) -> Any:
    """JSON-safe copy: NaN and ±inf become None (strict JSON has neither), numpy scalars become Python."""
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite_or_none(v) for v in value]
    if isinstance(value, np.ndarray):
        return _finite_or_none(value.tolist())
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    return value


def _clip(name: str, value: float) -> tuple[float, bool]:
    lo, hi = FITTED_RANGES[name]
    clipped = min(max(value, lo), hi)
    return clipped, clipped != value


def fitted_parameters(misses: dict, false: dict) -> dict[str, Any]:
    """The three PDFMHT constants (clipped to :data:`FITTED_RANGES`) and their raw values."""
    raw = {"detectability_timestep_ratio": misses["timestep_ratio"],
           "detectability_steady_state": misses["d_star"],
           "false_survival": false["survival"]}
    out: dict[str, Any] = {"raw": dict(raw), "clipped": {}, "fallback": []}
    for name, value in raw.items():
        if not math.isfinite(value):
            out[name], out["clipped"][name] = FALLBACK[name], False
            out["fallback"].append(name)
            continue
        out[name], out["clipped"][name] = _clip(name, float(value))
    return out


def write_fitted(path: Path, fitted: dict[str, Any], source: dict[str, Any]) -> None:
    """``fitted.yaml``: the three keys PDFMHT reads, provenance comments, and a ``source:`` mapping."""
    ranges = ", ".join(f"{k} in [{lo:g}, {hi:g}]" for k, (lo, hi) in FITTED_RANGES.items())
    header = [
        "# PDFMHT constants fitted by the detector-failure persistence analysis (framework/persistence).",
        f"# detector: {source.get('detector')} ({source.get('detections')})",
        f"# scenes: {source.get('scenes_spec')}  ({source.get('n_frames')} frames)",
        "# detectability: two-state Markov chain of 'scored GT detected' fitted to transition counts;",
        "#   a = 1 - P(hit|hit) + P(hit|miss), d* = P(hit|miss) / a. PDFMHT multiplies d by visibility",
        "#   separately; this chain also absorbs occlusion-driven misses of scored (partly occluded) cars.",
        "# false_survival: per-frame probability that a false detection recurs within 2 m (world) next frame,",
        "#   censoring-aware MLE over false tracks.",
        f"# Values are clipped to sane ranges ({ranges}); source.raw has the unclipped fits;",
        "#   an undefined fit (no data) takes a fallback (a = 0.75, d* = 0.99: PDFMHT's defaults; survival 0),",
        "#   listed in source.fallback.",
        "# tracker.calibration=<this file> reads the three keys and ignores source.",
    ]
    body = {name: float(fitted[name]) for name in FITTED_RANGES}
    text = "\n".join(header) + "\n" + yaml.safe_dump(body, sort_keys=True) + yaml.safe_dump(
        {"source": _finite_or_none(source)}, sort_keys=True, default_flow_style=None, width=100)
    atomic_write_text(path, text)


def load_fitted(path: str | Path) -> dict[str, float]:
    """The three PDFMHT keys of a ``fitted.yaml`` (``source`` ignored), checked to lie in their ranges."""
    data = yaml.safe_load(Path(path).read_text())
    out = {}
    for name, (lo, hi) in FITTED_RANGES.items():
        value = float(data[name])
        if not lo <= value <= hi:
            raise ValueError(f"{path}: {name} = {value} outside [{lo}, {hi}]")
        out[name] = value
    return out


def _fmt_ci(ci: list | None, digits: int = 3) -> str:
    if not ci or ci[0] is None or not all(math.isfinite(c) for c in ci):
        return "n/a"
    return f"[{ci[0]:.{digits}f}, {ci[1]:.{digits}f}]"


def _fmt_p(p: float, n_permutations: int | None = None) -> str:
    if n_permutations is not None and p <= 1 / (n_permutations + 1):
        return f"p = {p:.2g} (no permutation reached the observed count: the smallest p {n_permutations} can give)"
    if p == 0:
        return "p < 1e-300"
    return f"p = {p:.3g}"


def write_summary(path: Path, stats: dict) -> None:
    """``summary.md``: a short answer with the numbers and CIs."""
    m, f, fit = stats["misses"], stats["false_tracks"], stats["fitted"]
    ci, fci = m["ci95"], f["ci95"]
    perm, lr = m["permutation_test"], m["likelihood_ratio_test"]
    persistent = perm["p_value"] < 0.05 and m["autocorrelation"] > 0
    sp, bp = f["speed"], f["survival_by_mean_probability"]
    lines = [
        f"# Detector-failure persistence: {stats['detector']} on scenes {stats['scenes_spec']}",
        "",
        f"Detections: {stats['data']['detections']}; lidar: {stats['data']['lidar']}.",
        f"{m['n_obs']} scored GT observations of {m['n_objects']} vehicles in {stats['n_frames']} frames "
        f"({len(stats['scenes'])} scenes).",
        "",
        "## Are misses more persistent than independent ones?",
        "",
        f"**{'Yes' if persistent else 'No (not significantly)'}.** Miss rate q = {m['miss_rate']:.3f} "
        f"{_fmt_ci(ci['miss_rate'])}. Mean miss streak {m['mean_streak']:.2f} frames {_fmt_ci(ci['mean_streak'], 2)} "
        f"against {m['geometric_mean_streak']:.2f} for independent misses (1/(1−q); "
        f"{m['independent_mean_streak_finite']:.2f} allowing for segment ends): "
        f"{m['n_streaks']} streaks observed, {m['expected_streaks_independent']:.0f} expected if independent.",
        f"Lag-1 autocorrelation of the detected indicator {m['autocorrelation']:.3f} "
        f"{_fmt_ci(ci['autocorrelation'])} (0 if independent).",
        f"Within-segment permutation test (runs test, each object's miss count kept, {perm['n_permutations']} "
        f"permutations): {perm['observed']:.0f} miss→miss pairs vs {perm['null_mean']:.1f} ± {perm['null_std']:.1f}, "
        f"one-sided {_fmt_p(perm['p_value'], perm['n_permutations'])}. "
        "Likelihood-ratio test, Markov vs i.i.d. (pooled, χ²₁): "
        f"LR = {lr['statistic']:.1f}, one-sided {_fmt_p(lr['p_value'])}.",
        "",
        "## Two-state detectability chain",
        "",
        f"P(hit|hit) = p11 = {m['p11']:.3f} {_fmt_ci(ci['p11'])}, P(hit|miss) = p01 = {m['p01']:.3f} "
        f"{_fmt_ci(ci['p01'])}; steady-state detection {m['steady_state_detection']:.3f}; miss-streak half-life "
        f"{m['miss_half_life']:.2f} frames, correlation half-life {m['correlation_half_life']:.2f} frames.",
        "",
        "## False detections",
        "",
        f"{f['n_false_detections']} false detections ({stats['n_duplicates']} overlap a scored car: duplicates) "
        f"linked into {f['n_tracks']} false tracks ({f['n_censored']} censored at a scene end); "
        f"mean length {f['mean_length']:.2f} frames, longest {f['max_length']}.",
        f"Per-frame survival s = {f['survival']:.3f} {_fmt_ci(fci.get('survival'))} (censoring-aware MLE; "
        f"{f['survival_naive_uncensored']:.3f} ignoring censoring).",
        f"Speeds of the {sp['n_tracks']} tracks of ≥ {sp['min_frames']} frames: median {sp['median']:.2f} m/s, "
        f"90th percentile {sp['p90']:.2f} m/s; {100 * sp['static_fraction']:.0f} % "
        f"{_fmt_ci([100 * c for c in fci['static_fraction']] if fci.get('static_fraction') else None, 0)} "
        f"under {sp['static_threshold']:g} m/s (the paper assumes false objects are static); tracks of ≥ 10 "
        f"frames: {sp['by_min_length']['10']['n_tracks']}, median {sp['by_min_length']['10']['median']:.2f} m/s, "
        f"{100 * sp['by_min_length']['10']['static_fraction']:.0f} % static (short tracks' speeds carry "
        "position jitter, ≈ 7σ m/s per axis over 3 frames).",
        f"By mean probability: {bp['p_lt_0.5']['n_tracks']} tracks of p < 0.5 survive s = "
        f"{bp['p_lt_0.5']['survival']:.3f} {_fmt_ci(fci.get('survival_p_lt_0.5'))}, "
        f"{bp['p_ge_0.5']['n_tracks']} of p ≥ 0.5 survive s = {bp['p_ge_0.5']['survival']:.3f} "
        f"{_fmt_ci(fci.get('survival_p_ge_0.5'))}.",
        f"Detection probability: median {f['scores']['median_true']:.3f} (true) vs {f['scores']['median_false']:.3f} "
        f"(false); AUC of separating them {f['scores']['auc_true_vs_false']:.3f}.",
        "",
        "## Fitted PDFMHT constants (fitted.yaml)",
        "",
        f"detectability_timestep_ratio a = {fit['detectability_timestep_ratio']:.4f} "
        f"{_fmt_ci(ci['timestep_ratio'], 4)}, detectability_steady_state d* = "
        f"{fit['detectability_steady_state']:.4f} {_fmt_ci(ci['d_star'], 4)}, false_survival = "
        f"{fit['false_survival']:.4f} {_fmt_ci(fci.get('survival'), 4)}"
        + (f" (clipped: {', '.join(k for k, v in fit['clipped'].items() if v)})" if any(fit["clipped"].values())
           else "") + (f" (no data, fallback: {', '.join(fit['fallback'])})" if fit["fallback"] else "")
        + ". PDFMHT's defaults: a = 0.75, d* = 0.99.",
        "",
        f"95 % CIs: percentile bootstrap, {m['n_bootstrap']} resamples of GT tracks (misses) and of false tracks "
        f"(survival, speeds), seed {stats['seed']}.",
    ]
    atomic_write_text(path, "\n".join(lines) + "\n")


def _log_histogram(ax: Any, hist: dict, color: str, geometric_label: str) -> None:
    """Observed length fractions (bars) and the geometric law (line) on a log y axis.

    The y axis stops at a third of one count's fraction: below that the geometric law predicts
    less than a third of a streak, which no sample can show, and would squash the observed bars.
    """
    k = np.asarray(hist["length"])
    frac = np.asarray(hist["fraction"], float)
    total = max(int(np.sum(hist["count"])), 1)
    ax.bar(k, frac, color=color, alpha=0.7, label=f"observed (n = {total})")
    ax.plot(k, hist["geometric"], "k.-", label=geometric_label)
    if np.any(frac > 0):  # an empty histogram (no streaks, no false tracks) stays linear
        ax.set_yscale("log")
        ax.set_ylim(1 / (3 * total), 1.5)


def plot(path: Path, stats: dict, title: str) -> None:
    """``persistence.png``: the four panels of the module docstring."""
    m, f = stats["misses"], stats["false_tracks"]
    fig, axes = plt.subplots(1, 4, figsize=(18, 4.2), constrained_layout=True)
    h = m["streak_histogram"]
    ax = axes[0]
    _log_histogram(ax, h, "tab:blue", f"independent (geometric, q = {m['miss_rate']:.3f})")
    ax.set_xlabel("miss streak length [frames]")
    ax.set_ylabel("fraction of streaks")
    ax.set_title(f"misses: mean {m['mean_streak']:.2f} vs {m['geometric_mean_streak']:.2f}")
    ax.legend(fontsize=8)
    lh = f["length_histogram"]
    ax = axes[1]
    _log_histogram(ax, lh, "tab:red", f"geometric, s = {f['survival']:.3f}")
    ax.set_xlabel("false track length [frames]")
    ax.set_ylabel("fraction of false tracks")
    ax.set_title("false-track lengths")
    ax.legend(fontsize=8)
    ax = axes[2]
    speeds = np.asarray(f["speed"]["values"], float)
    if len(speeds):
        ax.hist(np.minimum(speeds, 20.0), bins=np.linspace(0, 20, 41), color="tab:red", alpha=0.7)
    ax.axvline(f["speed"]["static_threshold"], color="k", ls="--", lw=1)
    ax.set_xlabel("false-track speed [m/s] (≥ 3 frames; 20 = 20+)")
    ax.set_ylabel("false tracks")
    sf = f["speed"]["static_fraction"]
    ax.set_title(f"{100 * sf:.0f} % under 1 m/s" if sf is not None and math.isfinite(sf) else "speeds")
    ax = axes[3]
    sc = f["scores"]
    bins = np.asarray(sc["bins"])
    centres, width = (bins[1:] + bins[:-1]) / 2, np.diff(bins)
    for key, color, label in (("hist_true", "tab:blue", "true"), ("hist_false", "tab:red", "false")):
        counts = np.asarray(sc[key], float)
        ax.bar(centres, counts / max(counts.sum(), 1) / width, width=width, color=color, alpha=0.5, label=label)
    ax.set_xlabel("detection probability")
    ax.set_ylabel("density")
    ax.set_title(f"AUC {sc['auc_true_vs_false']:.3f}")
    ax.legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    atomic_save(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)


def analyse_collected(collected: Collected, n_bootstrap: int = 1000, seed: int = 0,
                      n_permutations: int = 1000) -> dict[str, Any]:
    """The statistics of :func:`analyse_persistence` from already collected records (no files)."""
    obj_keys, frames, detected = [], [], []
    for i, s in enumerate(collected.scenes):
        # Scene index × 2^32 + track id: one key per GT track of each scene.
        obj_keys.append(np.int64(i) * (1 << 32) + s.gt_track)
        frames.append(s.gt_frame)
        detected.append(s.gt_detected)
    segments = build_segments(np.concatenate(obj_keys), np.concatenate(frames), np.concatenate(detected))
    rng_m = np.random.default_rng(np.random.SeedSequence([seed, _SEED_MISSES]))
    rng_p = np.random.default_rng(np.random.SeedSequence([seed, _SEED_PERMUTATION]))
    misses, _ = analyse_misses(segments, n_bootstrap, rng_m, n_permutations, permutation_rng=rng_p)
    false_scenes = [FalseDetections(s.det_frame[s.det_is_false], s.det_xy[s.det_is_false],
                                    s.det_probability[s.det_is_false], s.motions, s.first, s.end)
                    for s in collected.scenes]
    true_p = np.concatenate([s.det_probability[s.det_is_tp] for s in collected.scenes])
    rng_f = np.random.default_rng(np.random.SeedSequence([seed, _SEED_FALSE]))
    false, _ = analyse_false_detections(false_scenes, true_p, n_bootstrap, rng_f)
    sensors: dict[str, dict[str, int]] = {}
    for s in collected.scenes:
        for name in np.unique(s.det_sensor):
            row = sensors.setdefault(str(name), {"kept": 0, "true": 0, "false": 0})
            here = s.det_sensor == name
            row["kept"] += int(here.sum())
            row["true"] += int((here & s.det_is_tp).sum())
            row["false"] += int((here & s.det_is_false).sum())
    return {
        "detector": collected.detector,
        "data": collected.data,
        "scenes": [[s.sequence, s.first, s.end] for s in collected.scenes],
        "n_frames": int(sum(s.end - s.first for s in collected.scenes)),
        "n_raw_detections": collected.n_raw_detections,
        "n_kept_detections": int(sum(len(s.det_frame) for s in collected.scenes)),
        "n_duplicates": int(sum(int(s.det_duplicate.sum()) for s in collected.scenes)),
        "n_ignored_matches": int(sum(int(s.det_is_ignored.sum()) for s in collected.scenes)),
        "sensors": sensors,
        "seed": seed,
        "misses": misses,
        "false_tracks": false,
        "fitted": fitted_parameters(misses, false),
    }


def analyse_persistence(settings: RunSettings, out_dir: Path, registry: Registry | None = None,
                        n_bootstrap: int = 1000, n_permutations: int = 1000) -> dict[str, Any]:
    """Run the detector alone over ``settings.scenes``, analyse its failures, write the four outputs.

    Returns the statistics written to ``stats.json`` (before non-finite values become ``null``).
    """
    out_dir = Path(out_dir)
    collected = collect(settings, registry)
    stats = analyse_collected(collected, n_bootstrap, settings.seed, n_permutations)
    stats["scenes_spec"] = settings.scenes if isinstance(settings.scenes, str) else list(settings.scenes)
    stats["config"] = {"detector": settings.detector, "eval": settings.eval.__dict__,
                       "dataset_root": str(settings.dataset_root), "lidar": settings.lidar, "seed": settings.seed,
                       "config_hash": settings.config_hash}
    m, f, fit = stats["misses"], stats["false_tracks"], stats["fitted"]
    source = {
        "detector": stats["detector"], "detections": stats["data"]["detections"],
        "scenes_spec": stats["scenes_spec"], "scenes": stats["scenes"], "n_frames": stats["n_frames"],
        "counts": {"gt_observations": m["n_obs"], "gt_tracks": m["n_objects"], "misses": m["n_miss"],
                   "miss_streaks": m["n_streaks"], "false_detections": f["n_false_detections"],
                   "false_tracks": f["n_tracks"], "censored_false_tracks": f["n_censored"]},
        "p11": m["p11"], "p01": m["p01"],
        "ci95": {"detectability_timestep_ratio": m["ci95"]["timestep_ratio"],
                 "detectability_steady_state": m["ci95"]["d_star"],
                 "false_survival": f["ci95"].get("survival"),
                 "p11": m["ci95"]["p11"], "p01": m["ci95"]["p01"]},
        "raw": fit["raw"], "clipped": fit["clipped"], "fallback": fit["fallback"],
        "seed": settings.seed, "n_bootstrap": n_bootstrap,
    }
    write_fitted(out_dir / "fitted.yaml", fit, source)
    atomic_write_json(out_dir / "stats.json", _finite_or_none(stats))
    write_summary(out_dir / "summary.md", stats)
    plot(out_dir / "persistence.png", stats, f"{stats['detector']}: {stats['data']['detections']} — scenes "
                                             f"{stats['scenes_spec']}")
    return stats
