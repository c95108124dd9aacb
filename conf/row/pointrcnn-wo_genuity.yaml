# @package _global_
# Paper Table II row "PointRCNN / w/o Genuity". Data: real PointRCNN detections.
# Equivalent command line: python run.py detector=pointrcnn tracker=pdfmht tracker.genuity=false
defaults:
  - override /detector: pointrcnn
  - override /tracker: pdfmht
tracker:
  genuity: false
row:
  name: pointrcnn-wo_genuity
  paper_row: "PointRCNN / w/o Genuity"
  data: "real PointRCNN detections"
  overrides: [tracker.genuity=false]   # the same settings as command-line overrides (run directory, cache key)
