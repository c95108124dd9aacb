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
  framework/tuning.py) → ``results/tune/<block>.{md,csv,yaml}`` and rows ``conf/row/<block>-cutoff_*.yaml``.
* ``report``: gather every ``metrics.json`` under ``results/`` into ``results/table.md`` / ``.csv``
  and one four-panel figure per detector.
* ``lidar_check``: simulate the eight embedded real KITTI object frames (and, when the tree has them, the real
  tracking sweeps of sequence 0000) and compare the simulated
  sweeps with the real ones (exit status 1 when a statistic is out of tolerance).
* ``detector_check``: run a lidar detector (``detector=voxeljones``) on the eight real KITTI object
  frames and write recall, false positives and timing to ``results/detector_check/<name>/``.
* ``train_detector``: train VoxelJones with xgboost on simulated sweeps of scenes 10–20
  (``train.out=<path.npz>``, ``train.frames_step=N``).

Errors in the input (a malformed file, an unknown plugin, a wrong path) end the program with one
line on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import errno
import json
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
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from framework.config import CONF_DIR, register_configs, run_variant, settings_from_config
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


REGISTRY = build_registry()
register_configs(REGISTRY)


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="config")
def main(cfg: DictConfig) -> None:
    """Hydra entry point (one job of a run or a multirun)."""
    hc = HydraConfig.get()
    try:
        if cfg.mode == "report":
            from framework.reports.tables import write_report

            table = write_report(Path(cfg.results_dir))
            print(f"{len(table)} runs -> {Path(cfg.results_dir) / 'table.md'}")
            return
        if cfg.mode == "check":
            from framework.tree_check import check_tree, format_report

            scenes = cfg.dataset.scenes
            report = check_tree(Path(cfg.dataset.root),
                                scenes if isinstance(scenes, str) else OmegaConf.to_container(scenes, resolve=True),
                                lidar=str(cfg.dataset.lidar))
            print(format_report(report, cfg.dataset.root))
            sys.exit(0 if report.ok else 1)
        if cfg.mode == "persistence":
            from framework.persistence.report import analyse_persistence

            settings = settings_from_config(cfg, Path(cfg.results_dir) / "persistence", "")
            scenes = cfg.dataset.scenes if isinstance(cfg.dataset.scenes, str) else "custom"
            name = cfg.detector.name + ("" if scenes == "paper" else f"_{scenes}")
            out_dir = Path(cfg.results_dir) / "persistence" / name
            analyse_persistence(settings, out_dir, REGISTRY)
            print(f"persistence of {cfg.detector.name} on scenes {scenes}: {out_dir / 'summary.md'}, "
                  f"fitted parameters {out_dir / 'fitted.yaml'} (use: tracker.calibration={out_dir / 'fitted.yaml'})")
            return
        if cfg.mode == "paper_table":
            from framework.reports.paper_table import write_paper_table

            table = write_paper_table(Path(cfg.results_dir))
            print(f"{int(table['mota'].notna().sum())} of {len(table)} paper rows reproduced -> "
                  f"{Path(cfg.results_dir) / 'paper_table.md'}")
            return
        if cfg.mode == "tune":
            from framework.tuning import tune_from_config

            tune_from_config(cfg, list(hc.overrides.task))
            return
        if cfg.mode == "lidar_check":
            from framework.lidar.tracking_check import TRACKING_FRAMES, tracking_check
            from framework.lidar.tracking_stats import frames_with_real_sweeps
            from framework.lidar.validation import lidar_check

            table, passed = lidar_check(Path(cfg.lidar_check.object_root), Path(cfg.lidar_check.out_dir))
            print(table.to_string(index=False))
            print(f"lidar check, object frames: {'PASSED' if passed else 'FAILED'} -> {cfg.lidar_check.out_dir}")
            wanted = OmegaConf.select(cfg, "lidar_check.tracking_frames", default=None)
            frames = frames_with_real_sweeps(cfg.dataset.root, TRACKING_FRAMES if wanted is None else list(wanted))
            if frames:  # the tree has real tracking sweeps of sequence 0000
                out_dir = Path(cfg.lidar_check.out_dir) / "tracking"
                tracking, tracking_passed = tracking_check(Path(cfg.dataset.root), out_dir, frames=frames,
                                                           cache_dir=Path(cfg.dataset.lidar_cache))
                print(tracking.to_string(index=False))
                print(f"lidar check, tracking sequence 0000 ({len(frames)} frames, held-out frames decide): "
                      f"{'PASSED' if tracking_passed else 'FAILED'} -> {out_dir / 'tracking_check.md'}")
                passed = passed and tracking_passed
            else:
                print(f"lidar check, tracking: no real sweeps of sequence 0000 under {cfg.dataset.root}, skipped")
            sys.exit(0 if passed else 1)
        if cfg.mode == "detector_check":
            from plugins.detectors.voxeljones.check import detector_check

            values = OmegaConf.to_container(cfg.detector, resolve=True)
            detector = REGISTRY.get("detector", cfg.detector.name).build(values)
            out_dir = Path(cfg.results_dir) / "detector_check" / cfg.detector.name
            result = detector_check(detector, Path(cfg.lidar_check.object_root), out_dir)
            print(json.dumps({k: v for k, v in result.items() if not isinstance(v, (list, dict))}, indent=1))
            print(f"-> {out_dir / 'detector_check.json'}")
            return
        if cfg.mode == "detector_table":
            from plugins.detectors.voxeljones.table import write_detector_table

            models = {"VoxelJones BT630 (authors')": "bt630"}
            ours = Path(cfg.train.out)
            if ours.is_file():
                models["VoxelJones, ours (xgboost, simulated scenes 10-20)"] = str(ours)
            table = write_detector_table(Path(cfg.results_dir), Path(cfg.lidar_check.object_root),
                                         Path(cfg.dataset.root), models, cache_dir=Path(cfg.dataset.lidar_cache))
            print(table.to_string(index=False))
            return
        if cfg.mode == "train_detector":
            from plugins.detectors.voxeljones.training import train_voxeljones

            out = Path(cfg.train.out)
            stats = train_voxeljones(Path(cfg.dataset.root), out, frames_step=int(cfg.train.frames_step),
                                     seed=int(cfg.seed))
            print(json.dumps(stats, indent=1, default=str))
            print(f"model -> {out}")
            return
        if cfg.mode != "run":
            raise PersistBenchError(f"unknown mode {cfg.mode!r}; available modes: run, check, report, paper_table, "
                                    "persistence, lidar_check, detector_check, detector_table, train_detector, tune")
        from framework.runner import cached_result, execute, plan_run

        row = OmegaConf.select(cfg, "row.overrides", default=None)
        variant = run_variant(cfg, list(hc.overrides.task), row, REGISTRY)
        output_dir = Path(hc.runtime.output_dir)
        settings = settings_from_config(cfg, output_dir, variant)
        plan = plan_run(settings, REGISTRY)  # validates every value before any work
        label = f"{cfg.detector.name}/{cfg.tracker.name}{'-' + variant if variant else ''}"
        if not cfg.force:
            cached, why = cached_result(plan)
            if cached is not None:
                print(f"{label}: cached ({why}; force=true reruns): MOTA {cached.get('mota', float('nan')):.1f} "
                      f"-> {output_dir}")
                return
        (output_dir / "failed.json").unlink(missing_ok=True)  # a rerun replaces an earlier failure
        metrics = execute(plan)
        print(f"{label}: MOTA {metrics['mota']:.1f}  MOTP {metrics['motp']:.1f}  HOTA {metrics['hota']:.1f}  "
              f"IDF1 {metrics['idf1']:.1f}  IDS {metrics['id_switches']}  n_gt {metrics['n_gt']}  "
              f"tracker {metrics['tracker_fps']:.0f} frames/s  -> {settings.output_dir}")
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
