"""PersistBench command line: ``python run.py detector=<name> tracker=<name> [key=value ...]``.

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

from __future__ import annotations

import errno
import logging
import os
import sys
import traceback
from pathlib import Path

import hydra
import yaml
from hydra.core.hydra_config import HydraConfig
from hydra.errors import ConfigCompositionException, MissingConfigException
from hydra.types import RunMode
from omegaconf import DictConfig
from omegaconf.errors import OmegaConfBaseException

from framework.api import ModeContext
from framework.config import CONF_DIR, register_configs
from framework.errors import PersistBenchError
from framework.plugins import build_registry

log = logging.getLogger("persistbench")


def _check_plugin_choice(argv: list[str], registry) -> None:
    """Fail early, in one line, on ``detector=typo`` (Hydra's own message is a multi-line listing)."""
    for arg in argv:
        for kind, table in (("detector", registry.detectors), ("tracker", registry.trackers)):
            if arg.startswith(f"{kind}="):
                for name in arg.split("=", 1)[1].split(","):
                    if name and name not in table:
                        print(f"error: unknown {kind} {name!r}; available {kind}s: {', '.join(sorted(table))}",
                              file=sys.stderr)
                        sys.exit(2)


try:
    REGISTRY = build_registry()
except PersistBenchError as _error:  # e.g. a checkout that was never installed (`pip install -e .`)
    print(f"error: {_error}", file=sys.stderr)
    sys.exit(2)
register_configs(REGISTRY)


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="config")
def main(cfg: DictConfig) -> None:
    """Hydra entry point (one job of a run or a multirun)."""
    hc = HydraConfig.get()
    try:
        spec = REGISTRY.get("mode", str(cfg.mode))  # unknown: one line listing the available modes
        status = spec.run(cfg, ModeContext(REGISTRY, tuple(hc.overrides.task), Path(hc.runtime.output_dir)))
        if status is not None:
            sys.exit(status)
    except (PersistBenchError, OSError) as error:
        message = str(error) if isinstance(error, PersistBenchError) else _os_error_line(error)
        if hc.mode != RunMode.MULTIRUN:
            if cfg.get("debug", False):
                raise
            print(f"error: {message}", file=sys.stderr)
            sys.exit(2)
        _record_failure(Path(hc.runtime.output_dir), message, None)
    except Exception as error:  # in a grid, one run's bug must not stop the others
        if hc.mode != RunMode.MULTIRUN:
            raise
        _record_failure(Path(hc.runtime.output_dir), f"{type(error).__name__}: {error}", traceback.format_exc())


def _record_failure(output_dir: Path, message: str, trace: str | None) -> None:
    """A failed run of a multirun: the error goes to its log and ``failed.json``; the grid goes on.

    The other runs' results are untouched (each run writes only its own directory, atomically), and
    :class:`framework.experiments.MultirunReport` lists every failure when the grid ends and makes
    the command exit 1.
    """
    log.error("run failed: %s%s", message, f"\n{trace}" if trace else "")
    print(f"error: {message} (run {output_dir}; the grid continues)", file=sys.stderr)
    from framework.experiments import grid_id
    from framework.io import atomic_write_json

    atomic_write_json(output_dir / "failed.json", {"error": message, "traceback": trace, "grid": grid_id()})


def _os_error_line(error: OSError) -> str:
    """A file-system failure (disk full, read-only, a file where a folder should be) in one line."""
    where = f"{error.filename}: " if error.filename else ""
    hint = " (free some space and run the same command again)" if error.errno == errno.ENOSPC else ""
    return f"{where}cannot write or read ({error.strerror or error}){hint}"


def _one_line(error: BaseException) -> str:
    """Hydra/OmegaConf messages span several lines (value, full_key, object_type): join them into one."""
    parts = [line.strip() for line in str(error).splitlines() if line.strip()]
    cause = error.__cause__
    if cause is not None and str(cause).strip() and str(cause).strip() not in " ".join(parts):
        parts += [line.strip() for line in str(cause).splitlines() if line.strip()]
    return "; ".join(parts)


if __name__ == "__main__":
    if {"--help", "-h"} & set(sys.argv[1:]):  # ours, not Hydra's (framework/cli_help.py says why)
        from framework.cli_help import help_text

        print(help_text(REGISTRY, CONF_DIR), end="")
        sys.exit(0)
    _check_plugin_choice(sys.argv[1:], REGISTRY)
    # Hydra would print a composition error over several lines and exit 1; with HYDRA_FULL_ERROR it
    # raises instead, and the error is reported here in one line with exit status 2, like our own.
    # HYDRA_FULL_ERROR=1 set by the user still shows the full traceback.
    # debug=true (or HYDRA_FULL_ERROR=1) shows tracebacks instead of one-line errors.
    wants_traceback = os.environ.get("HYDRA_FULL_ERROR") == "1" or "debug=true" in sys.argv[1:]
    os.environ["HYDRA_FULL_ERROR"] = "1"
    try:
        main()
    except KeyboardInterrupt:
        if wants_traceback:
            raise
        print("\ninterrupted; run the same command again to resume (finished runs are kept)", file=sys.stderr)
        sys.exit(130)
    except (ConfigCompositionException, MissingConfigException, OmegaConfBaseException, yaml.YAMLError) as error:
        if wants_traceback:
            raise
        print(f"error: config: {_one_line(error)}", file=sys.stderr)
        sys.exit(2)
    except OSError as error:  # Hydra creating or writing the run directory, before our code runs
        if wants_traceback:
            raise
        print(f"error: {_os_error_line(error)}", file=sys.stderr)
        sys.exit(2)
