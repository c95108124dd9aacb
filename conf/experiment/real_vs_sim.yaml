# @package _global_
# Real against simulated lidar on the one scene that has real KITTI tracking lidar (scene 0, the paper's frames
# 0-152): every lidar row, once with the embedded real HDL-64E sweeps and once with the simulator.
#   python run.py +experiment=real_vs_sim [hydra/launcher=joblib hydra.launcher.n_jobs=2]
# When it ends: results/real_vs_sim/scene0.{md,csv} (real and simulated side by side, with the difference) and
# one four-panel figure per detector (results/real_vs_sim/four_panel_<detector>.png).
# Finished runs with the same cache key are skipped, as in every grid.
hydra:
  mode: MULTIRUN
  sweep:
    dir: ${results_dir}/real_vs_sim/runs
  sweeper:
    params:
      +row: voxeljones-pdfmht,voxeljones-wo_detectability,voxeljones-wo_genuity,voxeljones-subselect,voxeljones-ab3dmot,realsim-pointrcnn_lidar_visibility,monogrnet-fusion,monogrnet-fusion_wo_genuity,monogrnet-fusion_wo_detectability
      dataset.lidar: real,simulated
dataset:
  scenes: ["0:0-153"]
