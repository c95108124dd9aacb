# @package _global_
# Not a paper row: "MonoGRNet + sparse lidar / w/o Genuity" (monogrnet-fusion_wo_genuity) with the detection cutoff chosen on
# scenes 10-20 (detections of probability <= 0.65 dropped), the same cutoff on every row of the monogrnet block.
# The tracker's own no-genuity cutoff is 0: the detector's cut replaces it (the same detections go).
# Written by: python run.py mode=tune tune.block=monogrnet  (results/tune/monogrnet.yaml); rerun it to retune, do not edit.
# Equivalent command line: python run.py detector=fusion tracker=pdfmht tracker.genuity=false +detector.camera_params.min_probability=0.65 tracker.no_genuity_min_probability=0
defaults:
  - override /detector: fusion
  - override /tracker: pdfmht
tracker:
  genuity: false
  no_genuity_min_probability: 0
detector:
  camera_params:
    min_probability: 0.65
row:
  name: monogrnet-cutoff_fusion_wo_genuity
  paper_row: MonoGRNet + sparse lidar / w/o Genuity, cutoff 0.65 (tuned on 10–20)
  data: mono3d from RRC 2D + 6 lasers of lidar (real for scene 0, simulated for scenes 1-9)
  base: monogrnet-fusion_wo_genuity
  cutoff:
    value: 0.65
    tuned_on: scenes 10-20 (dataset.scenes=train)
    objective: monogrnet-fusion_wo_genuity
    source: results/tune/monogrnet.yaml
