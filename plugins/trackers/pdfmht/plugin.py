"""The pluggy plugin module of tracker ``pdfmht`` (entry point ``plugins.trackers.pdfmht.plugin``)."""

from __future__ import annotations

from framework.api import TrackerSpec, hookimpl
from plugins.trackers.pdfmht.params import PDFMHTParams
from plugins.trackers.pdfmht.tracker import PDFMHT


def required_inputs(params: PDFMHTParams) -> frozenset[str]:
    """What PDFMHT reads besides the detections: lidar sweeps only with ``visibility=lidar``.

    The authors' occlusion map (:func:`framework.lidar.occlusion.lidar_visibility`) is computed
    from each frame's sweep; the other visibility modes (``constant``, ``tracks``) need no lidar.
    Laser batches of ``detector=fusion`` are detections, and that detector declares the lidar.
    """
    return frozenset({"lidar"}) if params.visibility == "lidar" else frozenset()


@hookimpl
def persistbench_trackers() -> list[TrackerSpec]:
    """The built-in ``pdfmht`` tracker."""
    return [TrackerSpec(name="pdfmht", factory=PDFMHT, params=PDFMHTParams,
                        summary="PDFMHT (Motro & Ghosh 2019): genuity + detectability + occupancy grid",
                        inputs=required_inputs)]
