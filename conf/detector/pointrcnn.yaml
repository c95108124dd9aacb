# Saved PointRCNN car detections (SPEC §1.3-1.4). Real detections: AB3DMOT's PointRCNN outputs.
defaults:
  - /schema/detector/pointrcnn@_here_
  - _self_
name: pointrcnn
path: ${dataset.root}/detections/pointrcnn   # a folder: NNNN.txt (AB3DMOT csv) or KITTI-object per-frame files
score_offset: 3.0           # probability = min(sigmoid(score - 3), 0.99)
max_probability: 0.99
min_probability: 0.03       # detections at or below are dropped
max_x: 57.0                 # region of interest: x < 57 m, |y| < 48 m
max_abs_y: 48.0
noise_std: [0.4, 0.4, 0.2, 0.5, 0.25]   # x, y, heading, half length, half width (authors' v2)
