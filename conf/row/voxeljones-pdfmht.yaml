# @package _global_
# Paper Table II row "Voxel Jones / PDFMHT". Data: VoxelJones (BT630); lidar (dataset.lidar=auto): real for scene 0, simulated for scenes 1-9.
# Equivalent command line: python run.py detector=voxeljones tracker=pdfmht
defaults:
  - override /detector: voxeljones
  - override /tracker: pdfmht
row:
  name: voxeljones-pdfmht
  paper_row: "Voxel Jones / PDFMHT"
  data: "VoxelJones (BT630); real lidar for scene 0, simulated for scenes 1-9"
