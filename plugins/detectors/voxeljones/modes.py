"""VoxelJones's own ``run.py`` modes: ``detector_check``, ``detector_table`` and ``train_detector``.

Registered by :mod:`plugins.detectors.voxeljones.plugin` through the ``persistbench_modes`` hook;
the heavy modules are imported when a mode runs.
"""

from __future__ import annotations

import json
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from framework.api import ModeContext, ModeSpec


def detector_check_mode(cfg: DictConfig, context: ModeContext) -> None:
    """``mode=detector_check``: a lidar detector on the eight real KITTI object frames (recall, FP, timing)."""
    from plugins.detectors.voxeljones.check import detector_check

    values = OmegaConf.to_container(cfg.detector, resolve=True)
    detector = context.registry.get("detector", cfg.detector.name).build(values)
    out_dir = Path(cfg.results_dir) / "detector_check" / cfg.detector.name
    result = detector_check(detector, Path(cfg.lidar_check.object_root), out_dir)
    print(json.dumps({k: v for k, v in result.items() if not isinstance(v, (list, dict))}, indent=1))
    print(f"-> {out_dir / 'detector_check.json'}")


def detector_table_mode(cfg: DictConfig, context: ModeContext) -> None:
    """``mode=detector_table``: the authors' BT630 model (and ours, when trained) on the object frames."""
    from plugins.detectors.voxeljones.table import write_detector_table

    models = {"VoxelJones BT630 (authors')": "bt630"}
    ours = Path(cfg.train.out)
    if ours.is_file():
        models["VoxelJones, ours (xgboost, simulated scenes 10-20)"] = str(ours)
    table = write_detector_table(Path(cfg.results_dir), Path(cfg.lidar_check.object_root),
                                 Path(cfg.dataset.root), models, cache_dir=Path(cfg.dataset.lidar_cache))
    print(table.to_string(index=False))


def train_detector_mode(cfg: DictConfig, context: ModeContext) -> None:
    """``mode=train_detector``: train VoxelJones with xgboost on simulated sweeps of scenes 10-20."""
    from plugins.detectors.voxeljones.training import train_voxeljones

    out = Path(cfg.train.out)
    stats = train_voxeljones(Path(cfg.dataset.root), out, frames_step=int(cfg.train.frames_step),
                             seed=int(cfg.seed))
    print(json.dumps(stats, indent=1, default=str))
    print(f"model -> {out}")


MODES = [
    ModeSpec("detector_check", detector_check_mode, "a lidar detector on the eight real KITTI object frames"),
    ModeSpec("detector_table", detector_table_mode, "VoxelJones models compared on the KITTI object frames"),
    ModeSpec("train_detector", train_detector_mode, "train VoxelJones with xgboost on simulated sweeps"),
]
