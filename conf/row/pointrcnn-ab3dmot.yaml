# @package _global_
# Paper Table II row "PointRCNN / AB3DMOT". Data: real PointRCNN detections.
# Equivalent command line: python run.py detector=pointrcnn tracker=ab3dmot
defaults:
  - override /detector: pointrcnn
  - override /tracker: ab3dmot
row:
  name: pointrcnn-ab3dmot
  paper_row: "PointRCNN / AB3DMOT"
  data: "real PointRCNN detections"
