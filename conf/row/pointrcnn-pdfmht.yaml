# @package _global_
# Paper Table II row "PointRCNN / PDFMHT". Data: real PointRCNN detections.
# Equivalent command line: python run.py detector=pointrcnn tracker=pdfmht
defaults:
  - override /detector: pointrcnn
  - override /tracker: pdfmht
row:
  name: pointrcnn-pdfmht
  paper_row: "PointRCNN / PDFMHT"
  data: "real PointRCNN detections"
