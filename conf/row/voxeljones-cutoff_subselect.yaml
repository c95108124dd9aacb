# @package _global_
# Not a paper row: "Voxel Jones / subselect environment" (voxeljones-subselect) with the detection cutoff chosen on
# scenes 10-20 (detections of probability <= 0.35 dropped), the same cutoff on every row of the voxeljones block.
# Written by: python run.py mode=tune tune.block=voxeljones  (results/tune/voxeljones.yaml); rerun it to retune, do not edit.
# Equivalent command line: python run.py detector=voxeljones tracker=pdfmht detector.subselect=0.33 detector.min_probability=0.35
defaults:
  - override /detector: voxeljones
  - override /tracker: pdfmht
detector:
  subselect: 0.33
  min_probability: 0.35
row:
  name: voxeljones-cutoff_subselect
  paper_row: Voxel Jones / subselect environment, cutoff 0.35 (tuned on 10–20)
  data: VoxelJones (BT630); real lidar for scene 0, simulated for scenes 1-9
  base: voxeljones-subselect
  cutoff:
    value: 0.35
    tuned_on: scenes 10-20 (dataset.scenes=train)
    objective: voxeljones-wo_genuity
    source: results/tune/voxeljones.yaml
