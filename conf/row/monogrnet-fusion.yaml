# @package _global_
# Paper Table II row "MonoGRNet + sparse lidar / PDFMHT". Data: mono3d from RRC 2D + 6 lasers of lidar (real for scene 0, simulated for scenes 1-9).
# Equivalent command line: python run.py detector=fusion tracker=pdfmht
defaults:
  - override /detector: fusion
  - override /tracker: pdfmht
row:
  name: monogrnet-fusion
  paper_row: "MonoGRNet + sparse lidar / PDFMHT"
  data: "mono3d from RRC 2D + 6 lasers of lidar (real for scene 0, simulated for scenes 1-9)"
