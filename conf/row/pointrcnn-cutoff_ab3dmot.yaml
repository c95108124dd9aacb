# @package _global_
# Not a paper row: "PointRCNN / AB3DMOT" (pointrcnn-ab3dmot) with the detection cutoff chosen on
# scenes 10-20 (detections of probability <= 0.5 dropped), the same cutoff on every row of the pointrcnn block.
# Written by: python run.py mode=tune tune.block=pointrcnn  (results/tune/pointrcnn.yaml); rerun it to retune, do not edit.
# Equivalent command line: python run.py detector=pointrcnn tracker=ab3dmot detector.min_probability=0.5
defaults:
  - override /detector: pointrcnn
  - override /tracker: ab3dmot
detector:
  min_probability: 0.5
row:
  name: pointrcnn-cutoff_ab3dmot
  paper_row: PointRCNN / AB3DMOT, cutoff 0.5 (tuned on 10–20)
  data: real PointRCNN detections
  base: pointrcnn-ab3dmot
  cutoff:
    value: 0.5
    tuned_on: scenes 10-20 (dataset.scenes=train)
    objective: pointrcnn-wo_genuity
    source: results/tune/pointrcnn.yaml
