"""The pluggy plugin module of tracker ``pdfmht`` (entry point ``plugins.trackers.pdfmht.plugin``)."""

from __future__ import annotations

from framework.hookspecs import hookimpl
from framework.plugins import TrackerSpec
from plugins.trackers.pdfmht.params import PDFMHTParams
from plugins.trackers.pdfmht.tracker import PDFMHT


@hookimpl
def persistbench_trackers() -> list[TrackerSpec]:
    """The built-in ``pdfmht`` tracker."""
    return [TrackerSpec(name="pdfmht", factory=PDFMHT, params=PDFMHTParams,
                        summary="PDFMHT (Motro & Ghosh 2019): genuity + detectability + occupancy grid")]
