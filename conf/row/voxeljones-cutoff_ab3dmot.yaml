# @package _global_
# Not a paper row: "Voxel Jones / AB3DMOT (not in the paper)" (voxeljones-ab3dmot) with the detection cutoff chosen on
# scenes 10-20 (detections of probability <= 0.35 dropped), the same cutoff on every row of the voxeljones block.
# Written by: python run.py mode=tune tune.block=voxeljones  (results/tune/voxeljones.yaml); rerun it to retune, do not edit.
# Equivalent command line: python run.py detector=voxeljones tracker=ab3dmot detector.min_probability=0.35
defaults:
  - override /detector: voxeljones
  - override /tracker: ab3dmot
detector:
  min_probability: 0.35
row:
  name: voxeljones-cutoff_ab3dmot
  paper_row: Voxel Jones / AB3DMOT (not in the paper), cutoff 0.35 (tuned on 10–20)
  data: VoxelJones (BT630); real lidar for scene 0, simulated for scenes 1-9
  base: voxeljones-ab3dmot
  cutoff:
    value: 0.35
    tuned_on: scenes 10-20 (dataset.scenes=train)
    objective: voxeljones-wo_genuity
    source: results/tune/voxeljones.yaml
