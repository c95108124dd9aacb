# @package _global_
# Not a paper row: "PointRCNN / w/o Genuity" (pointrcnn-wo_genuity) with the detection cutoff chosen on
# scenes 10-20 (detections of probability <= 0.5 dropped), the same cutoff on every row of the pointrcnn block.
# The tracker's own no-genuity cutoff is 0: the detector's cut replaces it (the same detections go).
# Written by: python run.py mode=tune tune.block=pointrcnn  (results/tune/pointrcnn.yaml); rerun it to retune, do not edit.
# Equivalent command line: python run.py detector=pointrcnn tracker=pdfmht tracker.genuity=false detector.min_probability=0.5 tracker.no_genuity_min_probability=0
defaults:
  - override /detector: pointrcnn
  - override /tracker: pdfmht
tracker:
  genuity: false
  no_genuity_min_probability: 0
detector:
  min_probability: 0.5
row:
  name: pointrcnn-cutoff_wo_genuity
  paper_row: PointRCNN / w/o Genuity, cutoff 0.5 (tuned on 10–20)
  data: real PointRCNN detections
  base: pointrcnn-wo_genuity
  cutoff:
    value: 0.5
    tuned_on: scenes 10-20 (dataset.scenes=train)
    objective: pointrcnn-wo_genuity
    source: results/tune/pointrcnn.yaml
