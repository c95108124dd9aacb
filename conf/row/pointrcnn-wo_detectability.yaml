# @package _global_
# Paper Table II row "PointRCNN / w/o Detectability". Data: real PointRCNN detections.
# Equivalent command line: python run.py detector=pointrcnn tracker=pdfmht tracker.detectability=false
defaults:
  - override /detector: pointrcnn
  - override /tracker: pdfmht
tracker:
  detectability: false
row:
  name: pointrcnn-wo_detectability
  paper_row: "PointRCNN / w/o Detectability"
  data: "real PointRCNN detections"
