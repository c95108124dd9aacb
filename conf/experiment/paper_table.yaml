# @package _global_
# Every row of the paper's tracking table (Table II) that PersistBench can produce, as one Hydra
# multirun: python run.py +experiment=paper_table
# Rows are conf/row/<block>-<name>.yaml; run one block with  '+row=glob(pointrcnn-*)'.
# Each row runs twice: on the paper's test scenes 0-9 (dataset.scenes=paper) and on the training scenes
# 10-20 (dataset.scenes=train), where its reporting threshold is chosen for the table's held-out column
# "MOTA, threshold from scenes 10-20" (framework/heldout.py). The <block>-cutoff_* rows (written by
# python run.py mode=tune tune.block=<block>) apply the detection cutoff chosen on scenes 10-20 to every
# row of the block.
# In parallel: add  hydra/launcher=joblib hydra.launcher.n_jobs=2  (or hydra/launcher=persistbench_slurm).
# Finished runs with the same config hash are skipped (force=true reruns them); when the multirun
# ends, results/paper_table.{md,csv,tex} and one four-panel figure per block are written.
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      +row: glob(*,exclude=realsim-*)   # realsim-* rows belong to +experiment=real_vs_sim
      dataset.scenes: paper,train       # test scenes 0-9, and 10-20 where the held-out threshold is chosen
