"""Moved to :mod:`framework.api` (the one public plugin API); kept as a re-export for old imports."""

from framework.api import Detector, PrioritisingTracker, TileSelectingDetector, Tracker  # noqa: F401
