# @package _global_
# Paper Table II row "MonoGRNet + sparse lidar / w/o Genuity". Data: mono3d from RRC 2D + 6 lasers of lidar (real for scene 0, simulated for scenes 1-9).
# The tracker ignores the camera's detections with probability <= 0.15 (tracker.no_genuity_min_probability, the
# authors' note; the other rows keep the detector's own 0.03), hence the name. The same cut on every row of
# the block, chosen on scenes 10-20: the <block>-cutoff_* rows of python run.py mode=tune.
# Equivalent command line: python run.py detector=fusion tracker=pdfmht tracker.genuity=false
defaults:
  - override /detector: fusion
  - override /tracker: pdfmht
tracker:
  genuity: false
row:
  name: monogrnet-fusion_wo_genuity
  paper_row: "MonoGRNet + sparse lidar / w/o Genuity, cutoff 0.15 (authors' note)"
  data: "mono3d from RRC 2D + 6 lasers of lidar (real for scene 0, simulated for scenes 1-9)"
