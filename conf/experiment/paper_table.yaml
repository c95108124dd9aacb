# @package _global_
# Every row of the paper's tracking table (Table II) that PersistBench can produce, as one Hydra
# multirun: python run.py +experiment=paper_table
# Rows are conf/row/<block>-<name>.yaml; run one block with  '+row=glob(pointrcnn-*)'.
# In parallel: add  hydra/launcher=joblib hydra.launcher.n_jobs=2  (or hydra/launcher=persistbench_slurm).
# Finished runs with the same config hash are skipped (force=true reruns them); when the multirun
# ends, results/paper_table.{md,csv,tex} and one four-panel figure per block are written.
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      +row: glob(*)
