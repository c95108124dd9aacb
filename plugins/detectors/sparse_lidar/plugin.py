"""Plugin entry point of the ``sparse_lidar`` detector (``detector=sparse_lidar``)."""

from __future__ import annotations

from framework.api import DetectorSpec, hookimpl
from plugins.detectors.sparse_lidar.detector import SparseLidar, SparseLidarParams


@hookimpl
def persistbench_detectors() -> list[DetectorSpec]:
    """The built-in ``sparse_lidar`` detector (6-laser segmentation of SPEC §5.2)."""
    return [DetectorSpec(name="sparse_lidar", factory=SparseLidar, params=SparseLidarParams,
                         summary="6-laser lidar segmentation into car boxes and position-only fragments (fusion)",
                         inputs=frozenset({"lidar"}))]
