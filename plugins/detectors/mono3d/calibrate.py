"""Fit the constants of ``mono3d`` on KITTI tracking scenes 10–20 (never 0–9, the evaluated scenes).

``python -m plugins.detectors.mono3d.calibrate`` prints the fitted values and the fit diagnostics;
:class:`~plugins.detectors.mono3d.params.Mono3DParams` ships them as defaults, and
``tests/detectors/test_mono3d.py`` refits and checks the defaults. ``--heldout`` also checks the
shipped probability mapping and the along-track range error on scenes 0–9 (a check only: nothing
is fitted there).

Data: the matched RRC detections of :mod:`.calibration_data`.

Fits (flat ground z = −1.65: the tracking tree embeds no lidar, so this is what the embedded
default sees):

* **probability** (:mod:`.probability_fit`): logistic regression of "matched" on logit(score), by maximum likelihood
  (p = sigmoid(a·logit(s) + b), monotone for a > 0). The alternative, logistic in the raw score,
  is compared by leave-one-sequence-out log loss within 10–20 and reported.
* **height range** (boxes cut neither at the top nor the bottom): the label centre's distance
  along the measured line of sight d ~ N(r_h(H) + height_centre_offset, σ_h²), r_h(H) the near
  face at depth f_y·H/(y2 − y1) (:func:`~plugins.detectors.mono3d.geometry.height_bev`) and
  σ_h = √(floor² + (ratio·r)² + (quadratic·r²)²) at the measured height range r; H, the offset and
  the three std terms by maximum likelihood with iterative 3-σ trimming (the tracker gates at
  4 σ: gross outliers, mostly occluded or merged boxes, are left to its clutter model and must not
  inflate the core noise), then corrected for the trimming (σ × 1/√(1 − 2cφ(c)/(2Φ(c) − 1)),
  c = 3). H comes out at the labelled KITTI car height (≈ 1.5 m) with a centre offset of ≈ 2.4 m:
  the box bottom is the near face's wheels, its top the far edge of the roof.
* **ground range** (boxes not cut at the image bottom): error e = (label centre − bottom-edge
  ground point)·line of sight. Model e ~ N(centre_offset, σ_g²), σ_g of the same form evaluated
  at the detector's reference range (the height range where usable:
  :func:`~plugins.detectors.mono3d.detector.reference_range`), the same trimmed fit.
  Heteroscedastic weighting makes the offset follow the near cars, whose range is informative.
  No range *bias* is corrected beyond the offset: far away its sign depends on the road (the
  climbing roads of 14–15 and 18–20 put cars too far, while the evaluated scenes' roads mostly
  fall away, which puts them too near), and the fused range leans on the height range there.
* **fusion**: not fitted beyond the two stds (inverse-variance weights; the gate of 3 σ is the
  trimming's), but checked: :func:`range_error_table` prints the along-track error of the
  ground-only and the fused range by label range bin, with the fused std the detector reports,
  and the fraction of disagreements in which the height range was the closer one.
* **across** (uncut boxes): error ~ N(0, (lateral_std + bearing_std·r)²), the same trimmed fit.
* **cut boxes** (:func:`~plugins.detectors.mono3d.geometry.truncation`): along, a constant
  offset and std for boxes cut at the bottom, every labelled car weighted once
  (:func:`fit_truncated` says why); across, a constant std for boxes cut at any edge.
* **heading** (:func:`fit_heading`, model in :mod:`plugins.detectors.mono3d.heading`): the prior
  modulo π (fraction along the ego lane and its std, against uniform) by maximum likelihood on
  the matched labels' headings; the aspect-ratio model (four coefficients, the log-aspect std and
  the outlier fraction) by maximum likelihood of the mixture on the matched boxes cut by no image
  border, local yaw = label heading − measured bearing, at the reference (height) range. For
  ``heading_method=constant`` (heading 0): ``heading_std`` is the root-mean-square of the
  flip-aware label heading (wrapped to [−π/2, π/2)), but at least π/8 so that the tracker's 4-σ
  gate still admits a car crossing at right angles. ``heading_std_floor`` (added to the
  posterior std) is not fitted but tuned on scenes 10–20 by pdfmht MOTA (:func:`fit_heading`).
* **size**: mean and std of the matched labels' half length, half width and half height.

``--report`` writes ``results/mono3d/errors.md``: range and heading error by label-range band on
the held-out scenes 0–9 (:func:`error_report`; evaluation only, nothing is fitted there).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize
from scipy.stats import norm

from plugins.detectors.mono3d.calibration_data import FIT_SEQUENCES, MatchedDetections, collect
from plugins.detectors.mono3d.geometry import along_across, range_std
from plugins.detectors.mono3d.heading import LOG_ASPECT_SPAN, AspectModel, heading_prior, wrap_half
from plugins.detectors.mono3d.matching import MATCH_IOU
from plugins.detectors.mono3d.probability_fit import fit_probability, log_loss, reliability

FloatArray = NDArray[np.float64]

#: Trimming of the noise fits, in standard deviations.
TRIM = 3.0
#: Smallest heading std: a perpendicular car (error π/2) stays inside the tracker's 4-σ gate.
MIN_HEADING_STD = math.pi / 8


# --- position noise -------------------------------------------------------------------------------

_TRIM_CONSISTENCY = 1.0 / math.sqrt(1.0 - 2 * TRIM * norm.pdf(TRIM) / (2 * norm.cdf(TRIM) - 1))


def trimmed_gaussian_fit(error: FloatArray, mean: Callable[[FloatArray], FloatArray | float],
                         sigma: Callable[[FloatArray], FloatArray | float], x0: Sequence[float],
                         bounds: Sequence[tuple[float | None, float | None]], max_rounds: int = 30,
                         weights: FloatArray | None = None) -> tuple[FloatArray, float]:
    """Maximum likelihood of error ~ N(mean(q), sigma(q)²) with iterative |z| < TRIM trimming.

    Returns the parameters and the inlier fraction. Parameters that scale ``sigma`` linearly must
    be multiplied by :data:`_TRIM_CONSISTENCY` by the caller (the trimmed set is narrower than the
    Gaussian it comes from). ``weights`` (one per row, default 1) weight each row's log-likelihood.
    """
    q = np.asarray(x0, np.float64)
    keep = np.ones(len(error), bool)
    w = np.ones(len(error)) if weights is None else np.asarray(weights, np.float64)

    def nll(params: FloatArray) -> float:
        s = np.broadcast_to(sigma(params), error.shape)[keep]
        m = np.broadcast_to(mean(params), error.shape)[keep]
        return float(np.sum(w[keep] * (np.log(s) + 0.5 * ((error[keep] - m) / s) ** 2)))

    for _ in range(max_rounds):
        q = minimize(nll, q, method="L-BFGS-B", bounds=bounds, options={"ftol": 1e-12, "gtol": 1e-9}).x
        new = np.abs((error - mean(q)) / sigma(q)) < TRIM
        if np.array_equal(new, keep):
            break
        keep = new
    return q, float(keep.mean())


_POSITIVE = (1e-6, None)


def _std_terms(q: Sequence[float]) -> dict[str, float]:
    """Trimming-corrected floor, ratio and quadratic std terms (all scale σ linearly)."""
    c = _TRIM_CONSISTENCY
    return {"floor": float(q[0] * c), "ratio": float(q[1] * c), "quadratic": float(q[2] * c)}


def fit_height(distance: FloatArray, height_range: Callable[[float], FloatArray]) -> dict[str, float]:
    """Distance d ~ N(r_h(H) + offset, σ(r_h(H) + offset)²), σ of :func:`geometry.range_std` form; trimmed ML.

    ``distance`` is the label centre's distance along the measured line of sight, ``height_range(H)``
    the near-face range for effective car height H (:meth:`MatchedDetections.height_range`).
    """
    def centre(q: FloatArray) -> FloatArray:
        return height_range(float(q[0])) + q[1]

    def sigma(q: FloatArray) -> FloatArray:
        return range_std(centre(q), q[2], q[3], q[4])

    q, inliers = trimmed_gaussian_fit(distance, centre, sigma, [1.5, 2.0, 0.3, 0.05, 0.001],
                                      [(0.5, 3.0), (None, None), _POSITIVE, _POSITIVE, _POSITIVE])
    terms = _std_terms(q[2:])
    return {"car_height": float(q[0]), "height_centre_offset": float(q[1]),
            "height_std_floor": terms["floor"], "height_std_ratio": terms["ratio"],
            "height_std_quadratic": terms["quadratic"], "height_inlier_fraction": inliers}


def fit_along(r: FloatArray, error: FloatArray, r_ground: FloatArray | None = None,
              from_ground: NDArray[np.bool_] | None = None) -> dict[str, float]:
    """Ground error ~ N(offset, floor² + (ratio·r)² + (quadratic·r²)²), trimmed ML (module docstring).

    ``r`` is the reference range; rows flagged ``from_ground`` take ``r_ground`` + offset instead
    (the detector's reference for boxes without a usable height, whose range is the ground's).
    """
    grounded = np.zeros(len(r), bool) if from_ground is None else from_ground
    rg = r if r_ground is None else r_ground

    def sigma(q: FloatArray) -> FloatArray:
        return range_std(np.where(grounded, rg + q[0], r), q[1], q[2], q[3])

    q, inliers = trimmed_gaussian_fit(error, lambda q: q[0], sigma, [float(np.median(error)), 0.3, 0.05, 0.003],
                                      [(None, None), _POSITIVE, _POSITIVE, _POSITIVE])
    terms = _std_terms(q[1:])
    return {"centre_offset": float(q[0]), "range_std_floor": terms["floor"], "range_std_ratio": terms["ratio"],
            "range_std_quadratic": terms["quadratic"], "along_inlier_fraction": inliers}


def fit_across(r: FloatArray, error: FloatArray) -> dict[str, float]:
    """Error ~ N(0, (lateral_std + bearing_std·r)²), trimmed ML."""
    q, inliers = trimmed_gaussian_fit(error, lambda q: 0.0, lambda q: q[0] + q[1] * r, [0.2, 0.002],
                                      [_POSITIVE, _POSITIVE])
    return {"lateral_std": float(q[0] * _TRIM_CONSISTENCY), "bearing_std": float(q[1] * _TRIM_CONSISTENCY),
            "across_inlier_fraction": inliers}


def track_weights(track: NDArray[np.int64]) -> FloatArray:
    """1 / (number of rows of the same labelled car): every car counts once, however long it was seen."""
    _, inverse, counts = np.unique(track, return_inverse=True, return_counts=True)
    return 1.0 / counts[inverse]


def fit_truncated(along: FloatArray, across: FloatArray, along_weights: FloatArray | None = None
                  ) -> dict[str, float]:
    """Constant noise of truncated boxes: along (offset, std) of bottom-cut boxes, across std of any cut.

    ``along_weights`` weight the along fit (:func:`track_weights` in :func:`fit_all`): the bottom-cut
    boxes of 10–20 come from few cars (82), and one car that the ego followed closely for 300
    frames of scene 15 (really cut, 2.7 m nearer than the bottom row's ground point) would
    otherwise set the offset for all (frame-weighted offset −1.2 m, car-weighted ≈ 0).
    """
    qa, _ = trimmed_gaussian_fit(along, lambda q: q[0], lambda q: q[1], [float(np.median(along)), 1.0],
                                 [(None, None), _POSITIVE], weights=along_weights)
    qc, _ = trimmed_gaussian_fit(across, lambda q: 0.0, lambda q: q[0], [0.5], [_POSITIVE])
    return {"truncated_centre_offset": float(qa[0]), "truncated_range_std": float(qa[1] * _TRIM_CONSISTENCY),
            "truncated_lateral_std": float(qc[0] * _TRIM_CONSISTENCY)}


def position_errors(data: MatchedDetections, measured: bool = False) -> dict[str, NDArray]:
    """Range, along- and across-line-of-sight errors [m] and cut flags of the matched, valid detections.

    The range is the label's, or with ``measured`` the bottom-edge ground point's. Errors are
    label − measurement with centre_offset = 0 (the ground range).
    """
    use = data.positive & data.valid
    along, across = along_across(data.label_xy[use], data.xy[use])
    xy = data.xy[use] if measured else data.label_xy[use]
    return {"range": np.hypot(xy[:, 0], xy[:, 1]), "along": along, "across": across,
            "bottom": data.bottom_cut[use], "side": data.side_cut[use], "rows": np.flatnonzero(use)}


def height_errors(data: MatchedDetections) -> dict[str, NDArray]:
    """Label distance along the height range's line of sight and the row index, matched rows with usable height."""
    use = data.positive & data.height_ok
    los = data.height_xy[use] / np.hypot(data.height_xy[use, 0], data.height_xy[use, 1])[:, None]
    return {"distance": np.einsum("ij,ij->i", data.label_xy[use], los), "rows": np.flatnonzero(use)}


def measured_bearing(data: MatchedDetections, car_height: float) -> FloatArray:
    """The detector's bearing [rad]: the ground point's, or the height range's near face without a ground point."""
    height = data.origin_xy + car_height * (data.height_xy - data.origin_xy)
    xy = np.where(data.valid[:, None], data.xy, height)
    return np.arctan2(xy[:, 1], xy[:, 0])


def fit_heading(data: MatchedDetections, car_height: float, height_centre_offset: float) -> dict[str, float]:
    """Heading prior and aspect-ratio model of :mod:`plugins.detectors.mono3d.heading`, by maximum likelihood.

    Prior: label headings modulo π of every matched box with a ground ray (as ``heading_std``).
    Aspect model: the matched boxes cut by no image border (the detector's ``usable`` boxes),
    local yaw = label heading − :func:`measured_bearing`, range = the height range (the
    detector's reference range for these boxes). Both mixtures are fitted whole (no trimming:
    the outlier fraction is a parameter). Not fitted: ``heading_std_floor`` (0.3 rad), chosen on
    scenes 10–20 by pdfmht camera-only MOTA (25.6, 25.8, 26.2, 26.4, 26.6, 26.7, 26.4 for floors 0,
    0.05, 0.1, 0.2, 0.3, 0.4, 0.6 rad; of the flat top 0.3–0.4 the smaller, which keeps more of
    the estimate's confidence), the tracker needing room for the heavy tail (|error| > 4 posterior
    stds in 3 % of the boxes: the mirror ambiguity and occluded boxes).
    """
    use = data.positive & data.valid
    hm = wrap_half(data.label_heading[use])
    prior = minimize(lambda q: -float(np.sum(np.log(heading_prior(hm, q[0], q[1])))), [0.8, 0.05],
                     method="L-BFGS-B", bounds=[(1e-3, 1 - 1e-3), (1e-3, 1.0)]).x
    ok = data.positive & data.height_ok & ~data.side_cut
    box = data.bbox2d[ok]
    log_a = np.log((box[:, 2] - box[:, 0]) / (box[:, 3] - box[:, 1]))
    local_yaw = data.label_heading[ok] - measured_bearing(data, car_height)[ok]
    rng = data.height_range(car_height)[ok] + height_centre_offset
    ok_a = (log_a > LOG_ASPECT_SPAN[0]) & (log_a < LOG_ASPECT_SPAN[1])

    def nll(q: FloatArray) -> float:
        return -float(np.sum(np.log(AspectModel(*q).likelihood(log_a[ok_a], local_yaw[ok_a], rng[ok_a]))))

    q = minimize(nll, [2.7, 1.1, -5.0, -2.0, 0.08, 0.01], method="L-BFGS-B",
                 bounds=[(0.1, 10), (0.1, 10), (-50, 50), (-50, 50), (1e-3, 1.0), (1e-6, 0.5)],
                 options={"ftol": 1e-12, "gtol": 1e-9}).x
    keys = ("aspect_side", "aspect_end", "aspect_side_near", "aspect_end_near", "aspect_log_std", "aspect_outlier")
    return {"heading_prior_weight": float(prior[0]), "heading_prior_std": float(prior[1]),
            **{k: float(v) for k, v in zip(keys, q, strict=True)}, "aspect_rows": float(ok_a.sum())}


def fit_all(root: str | Path | None = None, sequences: Sequence[int] = FIT_SEQUENCES,
            data: MatchedDetections | None = None) -> dict[str, float]:
    """Every fitted constant of :class:`~plugins.detectors.mono3d.params.Mono3DParams` (and diagnostics)."""
    if data is None:
        data = collect(root, sequences)
    if set(np.unique(data.sequence).tolist()) & set(range(10)):
        raise ValueError("mono3d calibration must not use the evaluated scenes 0-9")
    out = fit_probability(data)
    # Height range first: the ground noise is scaled with the reference range it defines.
    h = height_errors(data)
    out.update(fit_height(h["distance"], lambda H: data.height_range(H)[h["rows"]]))
    reference = data.height_range(out["car_height"]) + out["height_centre_offset"]
    height_ok = data.height_ok
    e = position_errors(data, measured=True)
    rows, bottom, cut = e["rows"], e["bottom"], e["bottom"] | e["side"]
    no_height = ~height_ok[rows]
    r_ref = np.where(no_height, e["range"], reference[rows])
    out.update(fit_along(r_ref[~bottom], e["along"][~bottom], e["range"][~bottom], no_height[~bottom]))
    out.update(fit_across(r_ref[~cut], e["across"][~cut]))
    out.update(fit_truncated(e["along"][bottom], e["across"][cut], track_weights(data.label_track[rows][bottom])))
    use = data.positive & data.valid
    heading = (data.label_heading[use] + np.pi / 2) % np.pi - np.pi / 2
    rms = float(np.sqrt(np.mean(heading**2)))
    out["heading_rms_flip_aware"] = rms
    out["heading_within_0.3"] = float(np.mean(np.abs(heading) < 0.3))
    out["heading_std"] = max(rms, MIN_HEADING_STD)
    out.update(fit_heading(data, out["car_height"], out["height_centre_offset"]))
    size = data.label_half_size[use]
    for k, name in enumerate(("half_length", "half_width", "half_height")):
        out[name] = float(np.mean(size[:, k]))
        out[f"{name}_std"] = float(np.std(size[:, k]))
    out.update(matched=float(use.sum()), bottom_cut=float(bottom.sum()), side_cut=float(e["side"].sum()),
               height_rows=float(len(h["rows"])))
    return out


#: The constants :func:`fit_all` fits, in the order they are printed.
FITTED = ("probability_slope", "probability_intercept", "car_height", "height_centre_offset", "height_std_floor",
          "height_std_ratio", "height_std_quadratic", "centre_offset", "range_std_floor", "range_std_ratio",
          "range_std_quadratic", "lateral_std", "bearing_std", "truncated_centre_offset", "truncated_range_std",
          "truncated_lateral_std", "heading_std", "heading_prior_weight", "heading_prior_std", "aspect_side",
          "aspect_end", "aspect_side_near", "aspect_end_near", "aspect_log_std", "aspect_outlier", "half_length",
          "half_length_std", "half_width", "half_width_std",
          "half_height")

def heldout_check(root: str | Path | None = None) -> dict[str, object]:
    """The shipped probability mapping on the evaluated scenes 0–9: a check only, never a fit.

    Returns the number of detections, the matched fraction, the log loss of the mapping and of the
    constant 10–20 matched fraction, and the reliability table.
    """
    from plugins.detectors.mono3d.detector import Mono3DParams, score_to_probability

    data = collect(root, range(10))
    use = ~data.ignored
    y = data.positive[use]
    p = score_to_probability(data.score[use], Mono3DParams())
    base = collect(root).positive
    return {"n": int(use.sum()), "matched_fraction": float(y.mean()), "log_loss": log_loss(p, y),
            "log_loss_constant": log_loss(np.full(len(y), base.mean()), y), "reliability": reliability(p, y)}


def main(argv: Sequence[str] | None = None) -> None:
    """Print the fitted constants, the shipped defaults and the fit diagnostics.

    ``--heldout`` also prints how the shipped probability mapping and range do on scenes 0–9
    (evaluation only: nothing is fitted there). ``--report [PATH]`` only writes and prints the
    held-out range and heading error table (:func:`error_report`, default ``results/mono3d/errors.md``).
    """
    import argparse

    from plugins.detectors.mono3d.error_report import (  # measuring imports fitting: deferred, no cycle
        REPORT_PATH,
        TABLE_BINS,
        error_report,
        format_error_report,
        format_range_table,
        range_error_table,
        robust_sd,
    )

    parser = argparse.ArgumentParser(prog="python -m plugins.detectors.mono3d.calibrate", description=__doc__.split(
        "\n")[0])
    parser.add_argument("--heldout", action="store_true", help="also check the mapping on scenes 0-9 (no fitting)")
    parser.add_argument("--report", nargs="?", const=str(REPORT_PATH), default=None, metavar="PATH",
                        help=f"only write the held-out (scenes 0-9) range and heading error report to PATH "
                             f"(default {REPORT_PATH}) and print it; nothing is fitted")
    args = parser.parse_args(argv)
    if args.report is not None:
        text = format_error_report(error_report())
        out = Path(args.report)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text + "\n")
        print(text)
        print(f"\nwritten to {out}")
        return
    from plugins.detectors.mono3d.detector import Mono3DParams, lateral_std, score_to_probability

    data = collect()
    fit = fit_all(data=data)
    shipped = Mono3DParams()
    print(f"mono3d calibration on tracking sequences {FIT_SEQUENCES[0]}-{FIT_SEQUENCES[-1]}, flat ground: "
          f"{len(data.score)} RRC detections, {int(fit['matched'])} matched to Car/Van (IoU >= {MATCH_IOU}), "
          f"{int(fit['ignored'])} ignored (in DontCare); cut boxes: {int(fit['bottom_cut'])} bottom, "
          f"{int(fit['side_cut'])} side")
    print(f"{'constant':24s} {'fitted':>10s} {'shipped':>10s}")
    for key in FITTED:
        print(f"{key:24s} {fit[key]:10.4f} {getattr(shipped, key):10.4f}")
    print(f"heading: RMS (flip-aware) {fit['heading_rms_flip_aware']:.4f} rad, {fit['heading_within_0.3']:.1%} "
          f"within 0.3 rad of 0 or pi; std floor pi/8 = {MIN_HEADING_STD:.4f}; aspect model on "
          f"{int(fit['aspect_rows'])} uncut boxes")
    print(f"inliers (|z| < {TRIM}): height range {fit['height_inlier_fraction']:.3f} "
          f"({int(fit['height_rows'])} boxes), ground range {fit['along_inlier_fraction']:.3f}, "
          f"across {fit['across_inlier_fraction']:.3f}")
    print(f"probability: {int(fit['n'])} detections, matched fraction {fit['positive_rate']:.3f}; "
          f"leave-one-sequence-out log loss [nats]: logit(score) {fit['loso_log_loss_logit']:.4f}, "
          f"score {fit['loso_log_loss_linear']:.4f}, constant {fit['loso_log_loss_constant']:.4f}")
    use = ~data.ignored
    p = score_to_probability(data.score[use], shipped)
    print("reliability on 10-20 (shipped mapping): p_lo-p_hi  n  mean p  matched fraction")
    for lo, hi, n, mean_p, frac in reliability(p, data.positive[use]):
        print(f"  {lo:.2f}-{hi:.2f} {n:6d}  {mean_p:.3f}  {frac:.3f}")
    e = position_errors(data, measured=True)
    clean = ~e["bottom"] & ~e["side"]
    print("across the line of sight, uncut boxes, by measured ground range: bin n robust_sd model_sd")
    for lo, hi in itertools.pairwise(TABLE_BINS):
        sel = clean & (e["range"] >= lo) & (e["range"] < hi)
        if sel.any():
            model = lateral_std(np.array([float(np.median(e["range"][sel]))]), np.zeros(1, bool), shipped)[0]
            print(f"  {lo:2.0f}-{hi:2.0f} {int(sel.sum()):5d} {robust_sd(e['across'][sel]):6.2f} {model:6.2f}")
    print(f"\nalong-track error (label - detector) on the fit scenes {FIT_SEQUENCES[0]}-{FIT_SEQUENCES[-1]}, shipped "
          "params, matched boxes not cut at the bottom, by label range:")
    print(format_range_table(range_error_table(FIT_SEQUENCES, shipped)))
    if args.heldout:
        check = heldout_check()
        print(f"held-out scenes 0-9 (check only, not fitted): {check['n']} detections, matched fraction "
              f"{check['matched_fraction']:.3f}, log loss {check['log_loss']:.4f} (constant: "
              f"{check['log_loss_constant']:.4f})")
        for lo, hi, n, mean_p, frac in check["reliability"]:
            print(f"  {lo:.2f}-{hi:.2f} {n:6d}  {mean_p:.3f}  {frac:.3f}")
        print("\nalong-track error on the held-out scenes 0-9 (check only, not fitted), shipped params:")
        print(format_range_table(range_error_table(range(10), shipped)))


if __name__ == "__main__":
    main()
