"""Every constant of PDFMHT, as config keys ``tracker.*`` with the authors' values (SPEC §1).

Each default is the value in the authors' final single-hypothesis code (kittitracking-pdfmht v2)
unless its comment says otherwise. The paper's two ablations are plain switches:
``genuity=false`` ("w/o genuity", the authors' NOFAKES) and ``detectability=false``
("w/o detectability", NODETECT).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from framework.api import param

#: ``visibility`` choices (the tracker's ``VISIBILITY_MODES``; lidar arrives with the lidar issue).
VISIBILITY_MODES = ("tracks", "constant", "lidar")
#: ``report_score`` choices: existence·genuity, or that times the probability of being within match distance.
REPORT_SCORES = ("existence", "localised")


@dataclass
class PDFMHTParams:
    """Config keys of tracker ``pdfmht`` (``conf/tracker/pdfmht.yaml``)."""

    #: fitted.yaml of mode=persistence: its detectability and false_survival replace these
    calibration: str = param("", path=True)
    # --- ablations (paper Table II) ---
    genuity: bool = param(True)  #: model persistent false positives (genuity); false = "w/o genuity"
    detectability: bool = param(True)  #: model persistent misses (detectability); false = "w/o detectability"
    #: with genuity=false, ignore detections with p ≤ this (authors' note)
    no_genuity_min_probability: float = param(0.15, ge=0, le=1)
    # --- association (SPEC §1.7, §1.9) ---
    #: 1 = single hypothesis (Hungarian, authors' v2); N > 1 = MHT with Murty k-best (v1)
    hypotheses: int = param(1, ge=1, le=1000, doc="memory and time grow with hypotheses × n_objects")
    #: object slots kept after pruning (v2: 120; v1 MHT: 400 with 100 hypotheses)
    n_objects: int = param(120, ge=1, le=10000)
    match_nll_offset: float = param(-6.0)  #: log-likelihood offset of the "new or false" hypothesis (v1 used -2)
    gate_sigma: float = param(4.0, gt=0)  #: per-dimension gate, d² > gate² (P + R) → forbidden
    #: rad; a detection facing the opposite way within this is a flipped match
    flip_tolerance: float = param(0.8, ge=0, le=math.pi / 2,
                                   doc="beyond π/2 a detection facing the same way would count as flipped")
    flip_cost: float = param(2.0, ge=0)  #: NLL penalty of a flipped-heading match
    # --- motion model (SPEC §1.2) ---
    dt: float = param(0.1, gt=0)  #: s, KITTI 10 Hz
    process_noise: list[float] = param([0.4, 0.4, 0.1, 0.2, 0.15, 1.7, 0.3], ge=0, length=7)
    #: ^ per √s for x, y, θ, l/2, w/2, v, ω
    turn_damping_variance: float = param(6.69, gt=0)  #: pseudo-measurement ω = 0 (keeps std ω ≈ 0.5 rad/s)
    new_speed_variance: float = param(25.0, gt=0)  #: Var(v) of a new object (std 5 m/s)
    new_turn_variance: float = param(0.25, gt=0)  #: Var(ω) of a new object
    recycle_std: float = param(8.0, gt=0)  #: m; objects more uncertain than this go back to the occupancy grid
    # --- existence, genuity, detectability (SPEC §1.5) ---
    survival: float = param(0.997, gt=0, le=1)  #: per step, all objects
    #: per step, a persistent false object (= survival: no difference, the authors')
    false_survival: float = param(0.997, ge=0, le=1)
    detectability_steady_state: float = param(0.99, gt=0, le=1)  #: d*, the detectability each step moves towards
    detectability_timestep_ratio: float = param(0.75, gt=0, le=1)  #: d ← d·(1 − a) + d*·a per step
    #: a used when detectability=false (misses independent in time)
    no_detectability_ratio: float = param(0.9999, gt=0, le=1)
    exist_object_ratio: float = param(0.65, gt=0, lt=1)  #: new-object existence 0.65·o / (0.65·o + 0.35)
    stationary_speed: float = param(3.5, gt=0)  #: m/s; genuity motion rule s = 3.5 / max(|v|, 3.5)
    min_stationaryness: float = param(0.3, ge=0, le=1)  #: floor of that motion rule's s
    #: running RMS of scores for the first N detections, then exponential 0.9/0.1
    rms_window: int = param(10, ge=0, le=1000)
    report_cutoff: float = param(0.1, ge=0, lt=1)  #: report objects with existence·genuity above this
    # --- region of interest (SPEC §1.5 prediction step 2) ---
    roi_slope: float = param(0.87, ge=0)  #: sides: inside when |y| ≤ slope·x + offset (roi_inner/outer)
    #: x_min, x_max, |y| offset: r halved
    roi_inner: list[float] = param([0.0, 55.0, 1.87], length=3)
    #: outside: r = 0
    roi_outer: list[float] = param([-5.0, 63.0, 6.0], length=3)
    # --- occupancy grid and visibility (SPEC §1.6) ---
    #: constant | tracks | lidar. Default constant, as the authors' code (SPEC §1.11): our own ``tracks``
    #: (shadows of the tracked boxes) measured worse on scenes 10-20 with PointRCNN (86.21 vs 85.56,
    #: w/o genuity 83.25 vs 82.98; docs/pdfmht_vs_authors.md D1); rows that measured better with it pin it
    visibility: str = param("constant", choices=VISIBILITY_MODES)
    #: tile visibility when visibility=constant (and unshadowed with tracks)
    constant_visibility: float = param(1.0, ge=0, le=1)
    min_visibility: float = param(0.05, ge=0, le=1)  #: floor of a shadowed check tile's visibility
    occupancy_entry: float = param(0.05, ge=0)  #: expected new untracked vehicles per tile per step
    # --- output ---
    prediction_heading_variance_scale: float = param(0.25, ge=0)  #: θ variance ÷ 4 before predicting ahead (authors')
    #: reported estimate score (issue 15): existence = existence·genuity (the authors'); localised = that ×
    #: P(true centre within the match region | the estimate's x-y covariance), see :mod:`.localisation`.
    #: Objects are still *reported* by existence·genuity > report_cutoff; only their score changes.
    #: Default localised: it won MOTA on train scenes 10-20 in every row measured (with visibility=tracks:
    #: PointRCNN +0.5..+0.9, mono3d +7.3, VoxelJones +1.5..+2.1, fusion +5.3..+7.5; with visibility=constant,
    #: PointRCNN +0.12..+0.49), ablations included. existence reproduces the authors' score.
    report_score: str = param("localised", choices=REPORT_SCORES)
    #: m, semi-axis of the match region along the estimate's heading: the evaluation matches at BEV IoU > 0.3;
    #: two 4.5 × 1.8 m cars keep IoU > 0.3 up to 2.42 m apart along (0.97 m across); the largest ellipse of
    #: that aspect inside the (hyperbolic) IoU > 0.3 region has 0.842 × those semi-axes (2.04, 0.82)
    report_match_along: float = param(2.04, gt=0)
    report_match_across: float = param(0.82, gt=0)  #: m, the same across the heading (see report_match_along)
    # --- camera + sparse lidar fusion (SPEC §5.3–5.6; used when laser batches arrive) ---
    fusion_laser_detectability: float = param(0.98, ge=0, le=1)  #: each laser's steady-state detectability
    fusion_box_log_rate: float = param(-2.0)  #: + log laser occupancy: a lidar box is clutter
    fusion_fragment_log_rate: float = param(0.5)  #: the same for a position-only fragment
    fusion_laser_evidence: float = param(0.5, ge=0)  #: laser grid += this per lidar return, then × decay
    fusion_laser_decay: float = param(0.5, ge=0, le=1)  #: the laser grid's factor per frame
    #: clip of the laser grid
    fusion_laser_occupancy_range: list[float] = param([0.05, 1.0], gt=0, le=1, length=2)
    fusion_bias_gain: float = param(0.2, ge=0, le=1)  #: steady-state gain of the camera range-bias feature
    #: bounds of the bias (authors' check)
    fusion_bias_range: list[float] = param([0.45, 2.1], gt=0, length=2)
    fusion_lidar_height: float = param(1.73, gt=0)  #: m, velodyne above the road (KITTI)
    fusion_beam_heights: list[float] = param([0.2, 1.1, 1.5, 2.0], min_length=1)
    #: ^ beam height above the road at the object's near edge: below the first or above the last → factor 0.1
    fusion_beam_factors: list[float] = param([1.0, 0.7, 0.3, 0.1], ge=0, le=1, min_length=1)
    #: ^ laser visibility factor for heights in [h0, h1), [h1, h2), [h2, h3), else the last

