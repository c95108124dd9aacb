# @package _global_
# Paper Table II row "Voxel Jones / subselect environment". Data: VoxelJones (BT630); lidar (dataset.lidar=auto): real for scene 0, simulated for scenes 1-9.
# Equivalent command line: python run.py detector=voxeljones tracker=pdfmht detector.subselect=0.33
defaults:
  - override /detector: voxeljones
  - override /tracker: pdfmht
detector:
  subselect: 0.33
row:
  name: voxeljones-subselect
  paper_row: "Voxel Jones / subselect environment"
  data: "VoxelJones (BT630); real lidar for scene 0, simulated for scenes 1-9"
