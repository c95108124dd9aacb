"""The framework's own ``run.py`` modes (``mode=<name>``): one function each, and their table.

This module is itself a plugin: the first entry point of our ``pyproject.toml`` (``framework``)
provides these modes through the ``persistbench_modes`` hook, as a plugin adds its own
(:mod:`framework.api`). Why not imported by :mod:`framework.plugins`: the modes call into every part
of the framework, which itself uses plugin discovery, so an import would close a cycle.
:func:`framework.plugins.build_registry` puts every mode in ``Registry.modes`` and ``run.py``
dispatches on it. Each mode is ``run(cfg, context) -> None | exit status``; heavy imports happen inside it,
so building the registry stays cheap.
"""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from framework.api import ModeContext, ModeSpec, hookimpl


def run_mode(cfg: DictConfig, context: ModeContext) -> None:
    """``mode=run``: run a detector and a tracker, evaluate, write the run directory."""
    from framework.config import run_variant, settings_from_config
    from framework.runner import cached_result, execute, plan_run

    variant = run_variant(cfg, context.registry)
    output_dir = context.output_dir
    settings = settings_from_config(cfg, output_dir, variant)
    plan = plan_run(settings, context.registry)  # validates every value before any work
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
          f"IDF1 {metrics['idf1']:.1f}  IDS {metrics['clear_id_switches']} (CLEAR; paper {metrics['id_switches']})  "
          f"n_gt {metrics['n_gt']}  tracker {metrics['tracker_fps']:.0f} frames/s  -> {settings.output_dir}")
    from framework.evaluation.scene_results import per_scene_console

    print(per_scene_console(metrics), flush=True)


def report_mode(cfg: DictConfig, context: ModeContext) -> None:
    """``mode=report``: every ``metrics.json`` under ``results/`` into ``table.md`` / ``.csv``, figures and
    ``report/index.html`` (the browsable page, :mod:`framework.reports.html`)."""
    from framework.reports.html import report_from_config
    from framework.reports.tables import write_report

    table = write_report(Path(cfg.results_dir))
    print(f"{len(table)} runs -> {Path(cfg.results_dir) / 'table.md'}")
    print(f"report page -> {report_from_config(cfg)}")


def check_mode(cfg: DictConfig, context: ModeContext) -> int:
    """``mode=check``: validate the KITTI tree at ``dataset.root``; exit status 1 on a problem."""
    from framework.tree_check import check_tree, format_report

    scenes = cfg.dataset.scenes
    report = check_tree(Path(cfg.dataset.root),
                        scenes if isinstance(scenes, str) else OmegaConf.to_container(scenes, resolve=True),
                        lidar=str(cfg.dataset.lidar))
    print(format_report(report, cfg.dataset.root))
    return 0 if report.ok else 1


def persistence_mode(cfg: DictConfig, context: ModeContext) -> None:
    """``mode=persistence``: how persistent the detector's failures are, with ``fitted.yaml``."""
    from framework.config import settings_from_config
    from framework.persistence.report import analyse_persistence

    settings = settings_from_config(cfg, Path(cfg.results_dir) / "persistence", "")
    scenes = cfg.dataset.scenes if isinstance(cfg.dataset.scenes, str) else "custom"
    name = cfg.detector.name + ("" if scenes == "paper" else f"_{scenes}")
    out_dir = Path(cfg.results_dir) / "persistence" / name
    analyse_persistence(settings, out_dir, context.registry)
    print(f"persistence of {cfg.detector.name} on scenes {scenes}: {out_dir / 'summary.md'}, "
          f"fitted parameters {out_dir / 'fitted.yaml'} (use: tracker.calibration={out_dir / 'fitted.yaml'})")


def paper_table_mode(cfg: DictConfig, context: ModeContext) -> None:
    """``mode=paper_table``: the paper's Table II beside ours, from the finished runs."""
    from framework.reports.paper_table import write_paper_table

    table = write_paper_table(Path(cfg.results_dir))
    print(f"{int(table['mota'].notna().sum())} of {len(table)} paper rows reproduced -> "
          f"{Path(cfg.results_dir) / 'paper_table.md'}")


def tune_mode(cfg: DictConfig, context: ModeContext) -> None:
    """``mode=tune``: choose a block's detection cutoff on scenes 10-20."""
    from framework.tune import tune_from_config

    tune_from_config(cfg)


def lidar_check_mode(cfg: DictConfig, context: ModeContext) -> int:
    """``mode=lidar_check``: compare simulated sweeps with real ones; exit status 1 when out of tolerance."""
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
    return 0 if passed else 1


def export_mode(cfg: DictConfig, context: ModeContext) -> None:
    """``mode=export``: a run's estimates above its chosen threshold as a KITTI benchmark submission folder."""
    from framework.errors import ConfigError
    from framework.export import export_run

    run = OmegaConf.select(cfg, "export.run", default=None)
    if not run:
        raise ConfigError("export.run is required: python run.py mode=export export.run=<run dir> [export.out=<dir>]")
    out = OmegaConf.select(cfg, "export.out", default=None) or Path(run) / "kitti_submission"
    done = export_run(Path(run), Path(out))
    print(f"exported {done['rows']} of {done['rows_in_run']} rows (score >= {done['threshold']:.6g}) of "
          f"{len(done['sequences'])} sequence(s) -> {Path(out) / 'data'}")


#: The framework's modes; plugins add theirs with the ``persistbench_modes`` hook.
FRAMEWORK_MODES = [
    ModeSpec("run", run_mode, "run a detector and a tracker, evaluate, write the run directory (default)"),
    ModeSpec("check", check_mode, "validate the KITTI tree at dataset.root"),
    ModeSpec("report", report_mode, "gather every metrics.json into results/table.md and figures"),
    ModeSpec("paper_table", paper_table_mode, "the paper's Table II beside ours"),
    ModeSpec("persistence", persistence_mode, "how persistent the detector's failures are"),
    ModeSpec("lidar_check", lidar_check_mode, "compare simulated lidar sweeps with real ones"),
    ModeSpec("tune", tune_mode, "choose a block's detection cutoff on scenes 10-20"),
    ModeSpec("export", export_mode, "a run's estimates as a KITTI tracking benchmark submission folder"),
]



@hookimpl
def persistbench_modes() -> list[ModeSpec]:
    """The framework's modes, provided like a plugin's (entry point ``framework``)."""
    return FRAMEWORK_MODES


__all__ = [
    "FRAMEWORK_MODES",
    "check_mode",
    "export_mode",
    "lidar_check_mode",
    "paper_table_mode",
    "persistbench_modes",
    "persistence_mode",
    "report_mode",
    "run_mode",
    "tune_mode",
]
