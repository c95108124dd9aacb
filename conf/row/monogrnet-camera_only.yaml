# @package _global_
# Paper Table II row "MonoGRNet / PDFMHT". Data: mono3d from RRC 2D (stand-in for MonoGRNet).
# Equivalent command line: python run.py detector=mono3d tracker=pdfmht
defaults:
  - override /detector: mono3d
  - override /tracker: pdfmht
row:
  name: monogrnet-camera_only
  paper_row: "MonoGRNet / PDFMHT"
  data: "mono3d from RRC 2D (stand-in for MonoGRNet)"
