# PDFMHT (Motro & Ghosh 2019), SPEC §1. Defaults are the authors' final (v2) values.
# Ablations of the paper's Table II: genuity=false (w/o genuity), detectability=false (w/o detectability).
defaults:
  - /schema/tracker/pdfmht@_here_
  - _self_
name: pdfmht
calibration: ""                         # fitted.yaml from mode=persistence: fitted detectability + false_survival
genuity: true                           # model persistent false positives (genuity); false = "w/o genuity"
detectability: true                     # model persistent misses (detectability); false = "w/o detectability"
no_genuity_min_probability: 0.15        # with genuity=false, ignore detections with p <= this (authors' note
                                        # in their PointRCNN reader: the no-genuity tracker works better with 0.15
                                        # than with the default 0.03). 0 keeps every detection.
hypotheses: 1                           # 1 = single hypothesis (Hungarian, authors' v2); N > 1 = MHT with Murty k-best (v1)
n_objects: 120                          # object slots kept after pruning (v2: 120; v1 MHT: 400 with 100 hypotheses)
match_nll_offset: -6.0                  # log-likelihood offset of the "new or false" hypothesis (v1 used -2)
gate_sigma: 4.0                         # per-dimension gate, d² > gate² (P + R) → forbidden
flip_tolerance: 0.8                     # rad; a detection facing the opposite way within this is a flipped match
flip_cost: 2.0                          # NLL penalty of a flipped-heading match
dt: 0.1                                 # s, KITTI 10 Hz
process_noise: [0.4, 0.4, 0.1, 0.2, 0.15, 1.7, 0.3]
turn_damping_variance: 6.69             # pseudo-measurement ω = 0 (keeps std ω ≈ 0.5 rad/s)
new_speed_variance: 25.0                # Var(v) of a new object (std 5 m/s)
new_turn_variance: 0.25                 # Var(ω) of a new object
recycle_std: 8.0                        # m; objects more uncertain than this go back to the occupancy grid
survival: 0.997                         # per step, all objects
false_survival: 0.997                   # per step, a persistent false object (= survival: the authors' model)
detectability_steady_state: 0.99
detectability_timestep_ratio: 0.75      # d ← d·(1 − a) + d*·a per step
no_detectability_ratio: 0.9999          # a used when detectability=false (misses independent in time)
exist_object_ratio: 0.65                # new-object existence 0.65·o / (0.65·o + 0.35)
stationary_speed: 3.5                   # m/s; genuity motion rule s = 3.5 / max(|v|, 3.5)
min_stationaryness: 0.3
rms_window: 10                          # running RMS of scores for the first N detections, then exponential 0.9/0.1
report_cutoff: 0.1                      # report objects with existence·genuity above this
roi_slope: 0.87
roi_inner: [0.0, 55.0, 1.87]            # x_min, x_max, |y| offset: r halved
roi_outer: [-5.0, 63.0, 6.0]            # outside: r = 0
visibility: constant                    # constant (the authors') | tracks (shadows of tracked boxes) | lidar
constant_visibility: 1.0                # tile visibility when visibility=constant (and unshadowed with tracks)
min_visibility: 0.05                    # floor of a shadowed check tile's visibility
occupancy_entry: 0.05                   # expected new untracked vehicles per tile per step
predict_frames: 10                      # 1-second prediction horizon (frames)
prediction_heading_variance_scale: 0.25 # θ variance ÷ 4 before predicting ahead (authors')
