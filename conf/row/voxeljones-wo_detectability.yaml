# @package _global_
# Paper Table II row "Voxel Jones / w/o Detectability". Data: VoxelJones (BT630); lidar (dataset.lidar=auto): real for scene 0, simulated for scenes 1-9.
# Equivalent command line: python run.py detector=voxeljones tracker=pdfmht tracker.detectability=false
defaults:
  - override /detector: voxeljones
  - override /tracker: pdfmht
tracker:
  detectability: false
row:
  name: voxeljones-wo_detectability
  paper_row: "Voxel Jones / w/o Detectability"
  data: "VoxelJones (BT630); real lidar for scene 0, simulated for scenes 1-9"
