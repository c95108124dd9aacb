# @package _global_
# Not a paper row: PDFMHT on PointRCNN with the lidar ground planes and line-of-sight occlusion (SPEC §1.6), one of
# the rows of +experiment=real_vs_sim (which runs it with real and with simulated lidar on scene 0).
# Equivalent command line: python run.py detector=pointrcnn tracker=pdfmht tracker.visibility=lidar
defaults:
  - override /detector: pointrcnn
  - override /tracker: pdfmht
tracker:
  visibility: lidar
row:
  name: realsim-pointrcnn_lidar_visibility
  paper_row: "PointRCNN / PDFMHT, lidar visibility (not in the paper)"
  data: "real PointRCNN detections; lidar for visibility only"
