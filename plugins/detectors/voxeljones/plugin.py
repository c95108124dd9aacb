"""Plugin entry point of the ``voxeljones`` detector (``detector=voxeljones``)."""

from __future__ import annotations

from framework.hookspecs import hookimpl
from framework.plugins import DetectorSpec
from plugins.detectors.voxeljones.detector import VoxelJones, VoxelJonesParams


@hookimpl
def persistbench_detectors() -> list[DetectorSpec]:
    """The built-in ``voxeljones`` lidar detector."""
    return [DetectorSpec(name="voxeljones", factory=VoxelJones, params=VoxelJonesParams,
                         summary="VoxelJones lidar car detector (boosted-tree cascade, authors' BT630 model)",
                         inputs=frozenset({"lidar"}))]
