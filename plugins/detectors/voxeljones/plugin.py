"""Plugin entry point of the ``voxeljones`` detector (``detector=voxeljones``) and its modes."""

from __future__ import annotations

from framework.api import DetectorSpec, ModeSpec, hookimpl
from plugins.detectors.voxeljones.detector import VoxelJones, VoxelJonesParams
from plugins.detectors.voxeljones.modes import MODES


@hookimpl
def persistbench_detectors() -> list[DetectorSpec]:
    """The built-in ``voxeljones`` lidar detector."""
    return [DetectorSpec(name="voxeljones", factory=VoxelJones, params=VoxelJonesParams,
                         summary="VoxelJones lidar car detector (boosted-tree cascade, authors' BT630 model)",
                         inputs=frozenset({"lidar"}))]


@hookimpl
def persistbench_modes() -> list[ModeSpec]:
    """``mode=detector_check``, ``mode=detector_table`` and ``mode=train_detector``."""
    return list(MODES)
