"""The config keys ``detector.*`` of ``mono3d`` and their checks.

Why a module of its own: the keys carry the constants fitted on scenes 10–20 (:mod:`.calibrate` refits
them and the tests compare), so they are what a reader looks up; the detector that uses them is
:mod:`.detector`.
"""

from __future__ import annotations

from dataclasses import dataclass

from framework.api import ConfigError, param

GROUND_CHOICES = ("flat", "lidar", "auto")
RANGE_METHODS = ("fused", "ground", "height")
HEADING_METHODS = ("aspect", "constant")
ORACLE_MODES = ("none", "range", "range_heading")


@dataclass
class Mono3DParams:
    """Config keys ``detector.*`` of ``mono3d``.

    Fitted by ``python -m plugins.detectors.mono3d.calibrate`` on tracking scenes 10–20 (flat
    ground, RRC boxes matched to labelled Car/Van boxes at image IoU ≥ 0.5); rounded values.
    """

    #: folder of NNNN.txt RRC files; empty = <embedded dataset root>/detections/rrc_2d_car
    path: str = param("", path=True)
    #: flat | lidar | auto (lidar planes when the frame has lidar, else flat)
    ground: str = param("auto", choices=GROUND_CHOICES)
    range_method: str = param("fused", choices=RANGE_METHODS)  #: fused | ground | height (module docstring)
    #: |r_g − r_h| beyond this many σ of the difference: height range alone (not fitted)
    fusion_gate: float = param(3.0, gt=0)
    camera_height: float = param(1.65, gt=0)  #: flat ground lies this far below the camera [m]
    #: a box within this many px of the image border is "cut" (geometry.truncation)
    truncation_margin: float = param(6.0, ge=0)
    # --- fitted: the values printed by `python -m plugins.detectors.mono3d.calibrate` (scenes 10-20 only),
    # rounded; tests/detectors/test_mono3d.py refits them and checks these defaults. ---
    probability_slope: float = param(0.596, gt=0)  #: p = sigmoid(slope·logit(score) + intercept)
    probability_intercept: float = param(1.441)  #: the intercept of that sigmoid
    car_height: float = param(1.504, gt=0)  #: effective car height H of the height range Z = f_y·H/(y2 − y1) [m]
    height_centre_offset: float = param(2.47)  #: car centre beyond the height range's near-face point [m]
    height_std_floor: float = param(0.261, ge=0)  #: height range std = √(floor² + (ratio·r)² + (quadratic·r²)²) [m]
    height_std_ratio: float = param(0.0564, ge=0)  #: height range std: its term proportional to range
    height_std_quadratic: float = param(0.00066, ge=0)  #: [1/m]
    centre_offset: float = param(0.96)  #: car centre beyond the bottom-edge ground point, along the line of sight [m]
    #: ground range std, the same form [m] (floor and ratio fit to 0: pure r²)
    range_std_floor: float = param(0.0, ge=0)
    range_std_ratio: float = param(0.0, ge=0)  #: ground range std: its term proportional to range
    range_std_quadratic: float = param(0.00713, ge=0)  #: [1/m]
    lateral_std: float = param(0.121, gt=0)  #: std across the line of sight = lateral_std + bearing_std·range [m]
    bearing_std: float = param(0.0, ge=0)  #: [rad]
    #: boxes cut at the image bottom: offset [m] (every car weighted once) ...
    truncated_centre_offset: float = param(-0.17)
    truncated_range_std: float = param(1.91, gt=0)  #: ... and constant std along the line of sight [m]
    truncated_lateral_std: float = param(0.68, gt=0)  #: boxes cut at any image edge: constant std across [m]
    #: aspect: heading modulo π from the box's aspect ratio and bearing (heading.py); constant: 0 with heading_std
    heading_method: str = param("aspect", choices=HEADING_METHODS)
    heading_std: float = param(0.3927, gt=0)  #: heading_method=constant: heading 0, this std [rad] (≥ π/8)
    # heading_method=aspect (heading.py), fitted on scenes 10-20 by calibrate.fit_heading. Prior of the heading
    # modulo π: weight·N(0, std²) + (1 − weight)·uniform (cars along the ego lane, or any way) ...
    heading_prior_weight: float = param(0.770, gt=0, lt=1)  #: weight of the along-the-lane part of that prior
    heading_prior_std: float = param(0.0448, gt=0, le=1)  #: [rad]
    # ... and box aspect ratio (x2 − x1)/(y2 − y1) = (side + side_near/r)|sin β| + (end + end_near/r)|cos β|
    # (β = heading − bearing, r the reference range [m]), log-normal with std log_std and an outlier fraction
    aspect_side: float = param(2.704, gt=0, le=10)  #: aspect ratio of a car seen from the side (far away)
    aspect_end: float = param(1.098, gt=0, le=10)  #: aspect ratio of a car seen from behind or ahead (far away)
    aspect_side_near: float = param(-7.07, ge=-50, le=50)  #: [m]
    aspect_end_near: float = param(-2.00, ge=-50, le=50)  #: [m]
    aspect_log_std: float = param(0.0772, gt=0, le=1)  #: std of the log aspect ratio around that model
    aspect_outlier: float = param(0.0039, ge=0, lt=1)  #: boxes whose aspect says nothing (occluded, merged)
    #: added in quadrature to the posterior's std [rad]; tuned (not fitted) on scenes 10-20 by pdfmht MOTA
    heading_std_floor: float = param(0.3, ge=0, le=1)
    half_length: float = param(1.93, gt=0)  #: measured half length [m] (clamped to [1.45, 2.45])
    half_length_std: float = param(0.20, gt=0)  #: std of the measured half length [m]
    half_width: float = param(0.82, gt=0)  #: measured half width [m] (clamped to [0.65, 1.2])
    half_width_std: float = param(0.053, gt=0)  #: std of the measured half width [m]
    half_height: float = param(0.76, ge=0)  #: box half height [m]; the box stands on the ground
    # --- region and probability cut (as the paper's sensors) ---
    max_probability: float = param(0.99, gt=0, le=1)  #: probabilities are clipped to at most this
    min_probability: float = param(0.03, ge=0, lt=1)  #: keep p > this
    min_x: float = param(-3.0)  #: region of interest, m: min_x < x < max_x, |y| < max_abs_y
    max_x: float = param(57.0)  #: region of interest: keep x < this [m]
    max_abs_y: float = param(48.0, ge=0)  #: region of interest: keep |y| < this [m]
    # --- diagnostic ---
    #: none | range | range_heading: DIAGNOSTIC ONLY, uses ground truth. Boxes matched to a labelled Car/Van
    #: (image IoU ≥ 0.5) get the label's true range on their own bearing (and, range_heading, its heading);
    #: the covariance stays the detector's; unmatched boxes keep their estimates.
    oracle: str = param("none", choices=ORACLE_MODES)
    #: oracle labels: folder of label_02 NNNN.txt files; empty = <embedded dataset root>/training/label_02.
    #: A declared input path: a label folder outside the embedded data names the run directory (inputs=...).
    label_path: str = param("", path=True)


def check_params(params: Mono3DParams) -> None:
    """Raise :class:`ConfigError` naming the key on a value ``mono3d`` cannot work with."""
    if params.ground not in GROUND_CHOICES:
        raise ConfigError(f"detector.ground must be one of {', '.join(GROUND_CHOICES)}; got {params.ground!r}")
    if params.range_method not in RANGE_METHODS:
        raise ConfigError(f"detector.range_method must be one of {', '.join(RANGE_METHODS)}; "
                          f"got {params.range_method!r}")
    for key, choices in (("heading_method", HEADING_METHODS), ("oracle", ORACLE_MODES)):
        if getattr(params, key) not in choices:
            raise ConfigError(f"detector.{key} must be one of {', '.join(choices)}; got {getattr(params, key)!r}")
    if not (0 < params.heading_prior_weight < 1 and 0 <= params.aspect_outlier < 1):
        raise ConfigError("detector mono3d: heading_prior_weight must lie in (0, 1) and aspect_outlier in [0, 1)")
    positive = ("lateral_std", "truncated_range_std", "truncated_lateral_std", "heading_std", "half_length_std",
                "half_width_std", "camera_height", "probability_slope", "car_height", "fusion_gate",
                "heading_prior_std", "aspect_log_std", "aspect_side", "aspect_end")
    bad = [name for name in positive if not getattr(params, name) > 0]
    bad += [name for name in ("range_std_floor", "range_std_ratio", "range_std_quadratic", "height_std_floor",
                              "height_std_ratio", "height_std_quadratic", "bearing_std", "half_height",
                              "truncation_margin") if not getattr(params, name) >= 0]
    if bad:
        raise ConfigError(f"detector mono3d: {', '.join(bad)} must be positive (floors, ratios, heights and "
                          "margins non-negative)")
    for kind in ("range", "height"):
        terms = [f"{kind}_std_{t}" for t in ("floor", "ratio", "quadratic")]
        if not any(getattr(params, t) > 0 for t in terms):
            raise ConfigError(f"detector mono3d: {', '.join(terms)} are all 0")
