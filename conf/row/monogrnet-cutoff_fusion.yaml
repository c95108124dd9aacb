# @package _global_
# Not a paper row: "MonoGRNet + sparse lidar / PDFMHT" (monogrnet-fusion) with the detection cutoff chosen on
# scenes 10-20 (detections of probability <= 0.65 dropped), the same cutoff on every row of the monogrnet block.
# Written by: python run.py mode=tune tune.block=monogrnet  (results/tune/monogrnet.yaml); rerun it to retune, do not edit.
# Equivalent command line: python run.py detector=fusion tracker=pdfmht +detector.camera_params.min_probability=0.65
defaults:
  - override /detector: fusion
  - override /tracker: pdfmht
detector:
  camera_params:
    min_probability: 0.65
row:
  name: monogrnet-cutoff_fusion
  paper_row: MonoGRNet + sparse lidar / PDFMHT, cutoff 0.65 (tuned on 10–20)
  data: mono3d from RRC 2D + 6 lasers of lidar (real for scene 0, simulated for scenes 1-9)
  base: monogrnet-fusion
  cutoff:
    value: 0.65
    tuned_on: scenes 10-20 (dataset.scenes=train)
    objective: monogrnet-fusion_wo_genuity
    source: results/tune/monogrnet.yaml
