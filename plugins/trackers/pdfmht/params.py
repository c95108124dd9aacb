"""Every constant of PDFMHT, as config keys ``tracker.*`` with the authors' values (SPEC §1).

Each default is the value in the authors' final single-hypothesis code (kittitracking-pdfmht v2)
unless its comment says otherwise. The paper's two ablations are plain switches:
``genuity=false`` ("w/o genuity", the authors' NOFAKES) and ``detectability=false``
("w/o detectability", NODETECT).
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class PDFMHTParams:
    """Config keys of tracker ``pdfmht`` (``conf/tracker/pdfmht.yaml``)."""

    calibration: str = ""  #: fitted.yaml of mode=persistence: its detectability and false_survival replace these
    # --- ablations (paper Table II) ---
    genuity: bool = True  #: model persistent false positives (genuity); false = "w/o genuity"
    detectability: bool = True  #: model persistent misses (detectability); false = "w/o detectability"
    no_genuity_min_probability: float = 0.15  #: with genuity=false, ignore detections with p ≤ this (authors' note)
    # --- association (SPEC §1.7, §1.9) ---
    hypotheses: int = 1  #: 1 = single hypothesis (Hungarian, authors' v2); N > 1 = MHT with Murty k-best (v1)
    n_objects: int = 120  #: object slots kept after pruning (v2: 120; v1 MHT: 400 with 100 hypotheses)
    match_nll_offset: float = -6.0  #: log-likelihood offset of the "new or false" hypothesis (v1 used -2)
    gate_sigma: float = 4.0  #: per-dimension gate, d² > gate² (P + R) → forbidden
    flip_tolerance: float = 0.8  #: rad; a detection facing the opposite way within this is a flipped match
    flip_cost: float = 2.0  #: NLL penalty of a flipped-heading match
    # --- motion model (SPEC §1.2) ---
    dt: float = 0.1  #: s, KITTI 10 Hz
    process_noise: list[float] = field(default_factory=lambda: [0.4, 0.4, 0.1, 0.2, 0.15, 1.7, 0.3])
    #: ^ per √s for x, y, θ, l/2, w/2, v, ω
    turn_damping_variance: float = 6.69  #: pseudo-measurement ω = 0 (keeps std ω ≈ 0.5 rad/s)
    new_speed_variance: float = 25.0  #: Var(v) of a new object (std 5 m/s)
    new_turn_variance: float = 0.25  #: Var(ω) of a new object
    recycle_std: float = 8.0  #: m; objects more uncertain than this go back to the occupancy grid
    # --- existence, genuity, detectability (SPEC §1.5) ---
    survival: float = 0.997  #: per step, all objects
    false_survival: float = 0.997  #: per step, a persistent false object (= survival: no difference, the authors')
    detectability_steady_state: float = 0.99
    detectability_timestep_ratio: float = 0.75  #: d ← d·(1 − a) + d*·a per step
    no_detectability_ratio: float = 0.9999  #: a used when detectability=false (misses independent in time)
    exist_object_ratio: float = 0.65  #: new-object existence 0.65·o / (0.65·o + 0.35)
    stationary_speed: float = 3.5  #: m/s; genuity motion rule s = 3.5 / max(|v|, 3.5)
    min_stationaryness: float = 0.3
    rms_window: int = 10  #: running RMS of scores for the first N detections, then exponential 0.9/0.1
    report_cutoff: float = 0.1  #: report objects with existence·genuity above this
    # --- region of interest (SPEC §1.5 prediction step 2) ---
    roi_slope: float = 0.87
    roi_inner: list[float] = field(default_factory=lambda: [0.0, 55.0, 1.87])  #: x_min, x_max, |y| offset: r halved
    roi_outer: list[float] = field(default_factory=lambda: [-5.0, 63.0, 6.0])  #: outside: r = 0
    # --- occupancy grid and visibility (SPEC §1.6) ---
    visibility: str = "tracks"  #: tracks | constant | lidar (lidar arrives with the lidar issue)
    constant_visibility: float = 1.0  #: tile visibility when visibility=constant (and unshadowed with tracks)
    min_visibility: float = 0.05  #: floor of a shadowed check tile's visibility
    occupancy_entry: float = 0.05  #: expected new untracked vehicles per tile per step
    # --- output ---
    predict_frames: int = 10  #: 1-second prediction horizon (frames)
    prediction_heading_variance_scale: float = 0.25  #: θ variance ÷ 4 before predicting ahead (authors')
    # --- camera + sparse lidar fusion (SPEC §5.3–5.6; used when laser batches arrive) ---
    fusion_laser_detectability: float = 0.98  #: each laser's steady-state detectability
    fusion_box_log_rate: float = -2.0  #: + log laser occupancy: a lidar box is clutter
    fusion_fragment_log_rate: float = 0.5  #: the same for a position-only fragment
    fusion_laser_evidence: float = 0.5  #: laser grid += this per lidar return, then × decay
    fusion_laser_decay: float = 0.5
    fusion_laser_occupancy_range: list[float] = field(default_factory=lambda: [0.05, 1.0])  #: clip of the laser grid
    fusion_bias_gain: float = 0.2  #: steady-state gain of the camera range-bias feature
    fusion_bias_range: list[float] = field(default_factory=lambda: [0.45, 2.1])  #: bounds of the bias (authors' check)
    fusion_lidar_height: float = 1.73  #: m, velodyne above the road (KITTI)
    fusion_beam_heights: list[float] = field(default_factory=lambda: [0.2, 1.1, 1.5, 2.0])
    #: ^ beam height above the road at the object's near edge: below the first or above the last → factor 0.1
    fusion_beam_factors: list[float] = field(default_factory=lambda: [1.0, 0.7, 0.3, 0.1])
    #: ^ laser visibility factor for heights in [h0, h1), [h1, h2), [h2, h3), else the last

