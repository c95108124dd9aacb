# The paper's evaluation (SPEC §2). Change a value only to study the evaluation itself.
defaults:
  - /schema/eval@_here_
  - _self_
iou_threshold: 0.3          # BEV IoU for a match: panels 1 and 3, MOTA
close_fit_iou: 0.7          # panel 2 "close-fit recall" (KITTI detection benchmark's car IoU)
prediction_iou: 0.1         # panel 4 (paper text; the authors' code used 0.3)
prediction_frames: 10       # 1 s ahead at 10 Hz
max_truncation: 0.5         # scored GT = Car passing KITTI "hard"
max_occlusion: 2
min_height_px: 25.0
fov_slope: 0.9              # estimates with |y| > 0.9 x + 3 are outside the camera's view
fov_offset: 3.0
max_image_truncation: 0.4   # estimates more than 40 % outside the image are dropped
min_estimate_height_px: 22.0
dontcare_overlap: 0.6       # estimates more than 60 % inside a DontCare box are dropped
camera_height: 1.65         # flat ground (no lidar ground planes) for the image projection
box_height: 1.7
