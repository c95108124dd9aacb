# Slurm through hydra-submitit-launcher (pip install -e ".[cluster]"):
#   python run.py +experiment=paper_table hydra/launcher=persistbench_slurm hydra.launcher.partition=<yours>
# One job per run; every run is single-process and needs about 2 GB (VoxelJones/fusion rows read the
# simulated-lidar cache: point dataset.lidar_cache at shared storage so jobs reuse it).
defaults:
  - submitit_slurm
timeout_min: 60
cpus_per_task: 2
mem_gb: 4
nodes: 1
tasks_per_node: 1
array_parallelism: 16
