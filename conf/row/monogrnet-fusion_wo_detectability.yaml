# @package _global_
# Paper Table II row "MonoGRNet + sparse lidar / w/o Detectability". Data: mono3d from RRC 2D + 6 lasers of lidar (real for scene 0, simulated for scenes 1-9).
# Equivalent command line: python run.py detector=fusion tracker=pdfmht tracker.detectability=false
defaults:
  - override /detector: fusion
  - override /tracker: pdfmht
tracker:
  detectability: false
row:
  name: monogrnet-fusion_wo_detectability
  paper_row: "MonoGRNet + sparse lidar / w/o Detectability"
  data: "mono3d from RRC 2D + 6 lasers of lidar (real for scene 0, simulated for scenes 1-9)"
