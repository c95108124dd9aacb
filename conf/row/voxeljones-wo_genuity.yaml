# @package _global_
# Paper Table II row "Voxel Jones / w/o Genuity". Data: VoxelJones (BT630); lidar (dataset.lidar=auto): real for scene 0, simulated for scenes 1-9.
# The tracker ignores detections with probability <= 0.15 (tracker.no_genuity_min_probability, the
# authors' note; the other rows keep the detector's own 0.03), hence the name. The same cut on every row of
# the block, chosen on scenes 10-20: the <block>-cutoff_* rows of python run.py mode=tune.
# Equivalent command line: python run.py detector=voxeljones tracker=pdfmht tracker.genuity=false
defaults:
  - override /detector: voxeljones
  - override /tracker: pdfmht
tracker:
  genuity: false
row:
  name: voxeljones-wo_genuity
  paper_row: "Voxel Jones / w/o Genuity, cutoff 0.15 (authors' note)"
  data: "VoxelJones (BT630); real lidar for scene 0, simulated for scenes 1-9"
