# @package _global_
# Paper Table II row "MonoGRNet + sparse lidar / w/o Genuity". Data: mono3d from RRC 2D + 6 lasers of simulated lidar.
# Equivalent command line: python run.py detector=fusion tracker=pdfmht tracker.genuity=false
defaults:
  - override /detector: fusion
  - override /tracker: pdfmht
tracker:
  genuity: false
row:
  name: monogrnet-fusion_wo_genuity
  paper_row: "MonoGRNet + sparse lidar / w/o Genuity"
  data: "mono3d from RRC 2D + 6 lasers of simulated lidar"
  overrides: [tracker.genuity=false]   # the same settings as command-line overrides (run directory, cache key)
