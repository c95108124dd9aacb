# @package _global_
# Paper Table II row "Voxel Jones / AB3DMOT (not in the paper)". Data: VoxelJones (BT630); lidar (dataset.lidar=auto): real for scene 0, simulated for scenes 1-9.
# Equivalent command line: python run.py detector=voxeljones tracker=ab3dmot
defaults:
  - override /detector: voxeljones
  - override /tracker: ab3dmot
row:
  name: voxeljones-ab3dmot
  paper_row: "Voxel Jones / AB3DMOT (not in the paper)"
  data: "VoxelJones (BT630); real lidar for scene 0, simulated for scenes 1-9"
