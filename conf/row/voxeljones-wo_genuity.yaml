# @package _global_
# Paper Table II row "Voxel Jones / w/o Genuity". Data: VoxelJones (BT630) on simulated lidar.
# Equivalent command line: python run.py detector=voxeljones tracker=pdfmht tracker.genuity=false
defaults:
  - override /detector: voxeljones
  - override /tracker: pdfmht
tracker:
  genuity: false
row:
  name: voxeljones-wo_genuity
  paper_row: "Voxel Jones / w/o Genuity"
  data: "VoxelJones (BT630) on simulated lidar"
  overrides: [tracker.genuity=false]   # the same settings as command-line overrides (run directory, cache key)
