# @package _global_
# Not a paper row: "MonoGRNet / PDFMHT" (monogrnet-camera_only) with the detection cutoff chosen on
# scenes 10-20 (detections of probability <= 0.65 dropped), the same cutoff on every row of the monogrnet block.
# Written by: python run.py mode=tune tune.block=monogrnet  (results/tune/monogrnet.yaml); rerun it to retune, do not edit.
# Equivalent command line: python run.py detector=mono3d tracker=pdfmht detector.min_probability=0.65
defaults:
  - override /detector: mono3d
  - override /tracker: pdfmht
detector:
  min_probability: 0.65
row:
  name: monogrnet-cutoff_camera_only
  paper_row: MonoGRNet / PDFMHT, cutoff 0.65 (tuned on 10–20)
  data: mono3d from RRC 2D (stand-in for MonoGRNet)
  base: monogrnet-camera_only
  cutoff:
    value: 0.65
    tuned_on: scenes 10-20 (dataset.scenes=train)
    objective: monogrnet-fusion_wo_genuity
    source: results/tune/monogrnet.yaml
