# @package _global_
# One short scene (frames 100-153 of scene 0, 53 frames with 4 scored cars) with PDFMHT and AB3DMOT on PointRCNN: a first
# run for new users and the quick end-to-end check in CI (a few seconds per run).
#   python run.py +experiment=smoke
dataset:
  scenes: ["0:100-153"]
results_dir: results/smoke   # its own tree: a short-scene run must never replace a paper-scene run
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      tracker: pdfmht,ab3dmot
