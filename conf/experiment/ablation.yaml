# @package _global_
# Genuity × detectability for one detector with PDFMHT (4 runs):
#   python run.py +experiment=ablation detector=voxeljones
defaults:
  - override /tracker: pdfmht
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      tracker.genuity: true,false
      tracker.detectability: true,false
