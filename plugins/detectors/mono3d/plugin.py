"""Plugin entry point of the ``mono3d`` detector (``detector=mono3d``)."""

from __future__ import annotations

from framework.api import DetectorSpec, hookimpl
from plugins.detectors.mono3d.detector import Mono3D
from plugins.detectors.mono3d.params import Mono3DParams


@hookimpl
def persistbench_detectors() -> list[DetectorSpec]:
    """The built-in ``mono3d`` camera detector (stand-in for MonoGRNet)."""
    return [DetectorSpec(name="mono3d", factory=Mono3D, params=Mono3DParams,
                         summary="camera BEV measurements from real RRC 2-D car detections [STAND-IN for MonoGRNet]")]
