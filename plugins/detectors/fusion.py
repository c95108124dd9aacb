"""Detector ``fusion``: a camera 3-D detector plus 6-laser sparse lidar, as separate sensor batches.

The paper's fused tracker treats "each laser as a separate sensor" and the camera as another, so
this detector does no fusing itself: it runs the camera detector (``mono3d`` — the embedded
stand-in built from real RRC 2-D detections — or ``monogrnet`` for users with MonoGRNet outputs)
and ``sparse_lidar`` on the same frame and returns one camera batch followed by one batch per
laser. PDFMHT sees laser batches and runs its fused loop
(:mod:`plugins.trackers.pdfmht.multisensor`); any other tracker receives the same batches, so a
third-party multi-sensor tracker can consume them too.

Why composition through the plugin registry: the camera part is any registered detector whose
batches are named ``camera``, so a user's own monocular detector fuses without code changes
(``detector.camera=<name>``, its keys under ``detector.camera_params``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from framework.api import ConfigError, Detections, Detector, DetectorSpec, FrameInputs, SequenceInfo, hookimpl, param
from framework.validation import validate_plugin_config


@dataclass
class FusionParams:
    """Config keys ``detector.*`` of ``fusion`` (``conf/detector/fusion.yaml``)."""

    camera: str = param("mono3d", allow_empty=False)  #: camera detector plugin: mono3d (embedded stand-in) or monogrnet
    #: that detector's keys (e.g. path)
    camera_params: dict[str, Any] = param({}, nested_paths=("path",))
    #: keys of sparse_lidar (e.g. rings)
    lidar_params: dict[str, Any] = param({})


class Fusion(Detector):
    """Camera batch + one batch per laser, from two registered detectors."""

    def __init__(self, params: FusionParams) -> None:
        from framework.plugins import build_registry  # the registry imports this module: resolve late

        registry = build_registry()
        if params.camera in ("fusion", "sparse_lidar"):
            raise ConfigError(f"detector.camera must be a camera detector (mono3d, monogrnet), got {params.camera!r}")
        self.params = params
        camera, lidar = registry.get("detector", params.camera), registry.get("detector", "sparse_lidar")
        # Checked here with their full keys, so a bad value reads detector.camera_params.<key>=..., not detector.<key>
        validate_plugin_config(camera, dict(params.camera_params), "detector", prefix="detector.camera_params")
        validate_plugin_config(lidar, dict(params.lidar_params), "detector", prefix="detector.lidar_params")
        self.camera: Detector = camera.build(dict(params.camera_params))
        self.lidar: Detector = lidar.build(dict(params.lidar_params))
        self.provenance = f"{self.camera.provenance} + {self.lidar.provenance}"
        self.is_stand_in = bool(self.camera.is_stand_in or self.lidar.is_stand_in)

    @property
    def cacheable(self) -> bool:  # type: ignore[override]
        """As cacheable as both detectors it fuses."""
        return bool(self.camera.cacheable and self.lidar.cacheable)

    def probability_cutoffs(self) -> dict[str, tuple[float, str | None]]:
        """The camera detector's cutoffs, under ``camera_params``, on the camera batch (``sparse_lidar`` has none)."""
        return {f"camera_params.{path}": (value, "camera")
                for path, (value, _) in self.camera.probability_cutoffs().items()}

    def start_sequence(self, info: SequenceInfo) -> None:
        """Both detectors read this sequence's inputs."""
        self.camera.start_sequence(info)
        self.lidar.start_sequence(info)

    def detect(self, inputs: FrameInputs) -> list[Detections]:
        """The camera's batches (renamed ``camera`` if they are not) followed by the lasers'."""
        camera = self.camera.detect(inputs)
        camera = [camera] if isinstance(camera, Detections) else list(camera)
        lasers = self.lidar.detect(inputs)
        lasers = [lasers] if isinstance(lasers, Detections) else list(lasers)
        return [_as_camera(b) for b in camera] + lasers


def _as_camera(batch: Detections) -> Detections:
    if batch.sensor == "camera":
        return batch
    return Detections(batch.frame, batch.boxes, batch.score, batch.probability, batch.covariance, "camera",
                      batch.extras)


@hookimpl
def persistbench_detectors() -> list[DetectorSpec]:
    """The built-in ``fusion`` detector."""
    return [DetectorSpec(name="fusion", factory=Fusion, params=FusionParams,
                         summary="camera 3-D detector (mono3d/monogrnet) + 6-laser sparse lidar, one batch per sensor",
                         inputs=frozenset({"lidar"}))]
