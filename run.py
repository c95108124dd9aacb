"""PersistBench command line: ``python run.py detector=<name> tracker=<name> [key=value ...]``.

``persistbench ...`` (installed by ``pip install -e .``) is the same command from any directory: both call
:func:`framework.cli.cli`. ``--help`` lists what can run; ``tracker=<name> --help`` (or ``detector=``)
lists every key of that plugin with its default, range and meaning.

Modes (``mode=``):

* ``run`` (default): run a detector and a tracker on the chosen scenes, evaluate, write
  ``metrics.json``, ``curves.csv``, ``four_panel.png``, ``estimates/`` and ``predictions/`` into
  ``results/runs/<detector>/<tracker>[-<variant>]/``.
* ``check``: validate the KITTI tree at ``dataset.root`` (labels, calibration, ego poses, velodyne,
  detection folders) with the runner's own parsers and print a table; exit status 1 on a problem.
* ``persistence``: how persistent the detector's failures are (miss streaks, false-object tracks,
  fitted detectability chain and false-object survival) → ``results/persistence/<detector>[_<scenes>]/``
  with ``fitted.yaml`` for ``tracker.calibration=``.
* ``paper_table``: the paper's Table II beside ours, one row per paper row, from the finished
  runs (``results/paper_table.md``, ``.csv``, ``.tex``); ``+experiment=paper_table`` runs them.
* ``tune``: choose a block's detection cutoff on scenes 10–20 (``tune.block=<block>``, ``tune.values=[...]``;
  framework/tune.py) → ``results/tune/<block>.{md,csv,yaml}`` and rows ``conf/row/<block>-cutoff_*.yaml``.
* ``report``: gather every ``metrics.json`` under ``results/`` into ``results/table.md`` / ``.csv``
  and one four-panel figure per detector.
* ``lidar_check``: simulate the eight embedded real KITTI object frames (and, when the tree has them, the real
  tracking sweeps of sequence 0000) and compare the simulated
  sweeps with the real ones (exit status 1 when a statistic is out of tolerance).
Modes come from a registry (``Registry.modes``): the framework's in :mod:`framework.modes`, a
plugin's through the ``persistbench_modes`` hook (VoxelJones adds the last three below, from
``plugins/detectors/voxeljones/modes.py``); ``mode=<unknown>`` is a one-line error listing them.

* ``detector_check``: run a lidar detector (``detector=voxeljones``) on the eight real KITTI object
  frames and write recall, false positives and timing to ``results/detector_check/<name>/``.
* ``train_detector``: train VoxelJones with xgboost on simulated sweeps of scenes 10–20
  (``train.out=<path.npz>``, ``train.frames_step=N``).
* ``detector_table``: VoxelJones models (the authors' BT630, ours when trained) on the object frames.

Errors in the input (a malformed file, an unknown plugin, a wrong path) end the program with one
line on stderr and exit status 2, never a traceback.
"""

from framework.cli import REGISTRY, cli, main  # noqa: F401  (scripts and tests use run.REGISTRY and run.main)

if __name__ == "__main__":
    cli()
