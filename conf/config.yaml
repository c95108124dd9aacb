# PersistBench top-level config. Every key can be overridden on the command line (key=value).
defaults:
  - dataset: kitti          # KITTI tracking training tree (embedded data by default)
  - detector: pointrcnn     # conf/detector/<name>.yaml, or any plugin's name
  - tracker: pdfmht         # conf/tracker/<name>.yaml, or any plugin's name
  - eval: paper             # the paper's evaluation policy (SPEC §2)
  - _self_

mode: run                   # run | check | report | paper_table | persistence | lidar_check | export | detector_check | detector_table | train_detector | tune
seed: 0                     # seeds every random choice (per sequence: SeedSequence([seed, sequence]))
progress: true              # one bar per run on a terminal, one line per scene in a log; false: neither
results_dir: results        # where runs and reports go (relative to the working directory)
debug: false               # true: tracebacks instead of one-line errors (as HYDRA_FULL_ERROR=1)
force: false                # true: rerun even when metrics.json exists for the same resolved config (hash)
lidar_check:                # mode=lidar_check: the real KITTI object frames the simulator is validated on
  object_root: ${pb_data:kitti_object}
  out_dir: ${results_dir}/lidar
  tracking_frames: null     # frames of sequence 0000 compared with their real sweeps (dataset.root); null = all 0-153
export:                     # mode=export: a run's estimates as a KITTI tracking benchmark submission (<out>/data/NNNN.txt)
  run: null                 # the run directory (results/runs/<detector>/<tracker>...), required
  out: null                 # the submission folder; null = <run>/kitti_submission

hydra:
  run:
    # results/runs/<detector>/<tracker>[-<variant>]; the variant is every value that differs from its default (framework.config.variant_name)
    dir: ${results_dir}/runs/${detector.name}/${tracker.name}${pb_suffix:${detector.name},${tracker.name}}
  sweep:
    dir: ${results_dir}/runs
    subdir: ${detector.name}/${tracker.name}${pb_suffix:${detector.name},${tracker.name}}
  job:
    name: run               # run.log in each run directory, for python run.py and persistbench alike
    chdir: false
  callbacks:
    progress:               # runs done / to do, and results/paper_table.* when a multirun ends
      _target_: framework.experiments.MultirunReport
report:                     # mode=report: also results/report/index.html, a static page (tables, figures, animations)
  animate: true             # draw each run's bird's-eye GIF of one scene (cached next to the run); false = none
  scene: 0                  # which of a run's scenes is animated: an index into the run's scenes (0 = its first)
  max_frames: 150           # frames drawn, from the start of that scene (keeps a GIF small)
  dpi: 72                   # GIF resolution (72: 331 x 360 pixels)
tune:                       # mode=tune: a detection cutoff chosen on scenes 10-20 for every row of a block
  block: null               # pointrcnn | voxeljones | monogrnet (required)
  values: [0, 0.08, 0.15, 0.25, 0.35, 0.5, 0.65, 0.8]
  objective: wo_genuity     # the row whose train-scene MOTA picks the cutoff (or: mean)
  n_jobs: 1
  grid: full                # full: every row at every cutoff | objective: the objective row only, the others at the choice
  write_rows: true          # write conf/row/<block>-cutoff_<name>.yaml with the chosen cutoff
train:                      # mode=train_detector (VoxelJones on simulated sweeps of scenes 10-20)
  out: ${pb_data:voxeljones}/persistbench_vj.npz   # our trained model (embedded)
  frames_step: 10           # use every 10th frame of each training scene
