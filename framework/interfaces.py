"""The two roles a plugin can fill: :class:`Detector` and :class:`Tracker`.

They are small ABCs (DESIGN §3.2) so that a plugin missing a method fails when it is built, not
halfway through a sequence. The runner calls, per sequence, ``start_sequence(info)`` once and
then, per frame, ``detect(inputs)`` followed by ``step(inputs, batches)``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from framework.types import Detections, FrameInputs, SequenceInfo, TrackEstimates


class Detector(ABC):
    """Turns one frame's inputs into detection batches.

    Attributes
    ----------
    provenance
        One line naming what the detections are made of, shown beside every result
        (e.g. ``"real PointRCNN detections (AB3DMOT's saved outputs)"``). Stand-ins must say so.
    is_stand_in
        True when the detections are not the real detector's (simulated lidar, mono3d from 2D).
    """

    provenance: str = "unknown"
    is_stand_in: bool = False

    def start_sequence(self, info: SequenceInfo) -> None:  # noqa: B027 - optional hook
        """Prepare for a new sequence (load files, reset state). Default: nothing."""

    @abstractmethod
    def detect(self, inputs: FrameInputs) -> Detections | Sequence[Detections]:
        """Detections of frame ``inputs.frame``: one batch, or one batch per sensor."""


class Tracker(ABC):
    """Consumes detection batches frame by frame and reports estimates."""

    def start_sequence(self, info: SequenceInfo) -> None:  # noqa: B027 - optional hook
        """Forget every track and prepare for a new sequence. Default: nothing."""

    @abstractmethod
    def step(self, inputs: FrameInputs, detections: Sequence[Detections]) -> TrackEstimates:
        """Advance one frame: apply ego motion, predict, update with ``detections``, report.

        ``detections`` holds one batch per sensor (usually one). The returned estimates may carry
        ``predicted[h]`` for the prediction horizon ``h`` the tracker was configured with, placed
        in frame ``inputs.frame + h`` using ``inputs.future_ego``.
        """


@runtime_checkable
class TileSelectingDetector(Protocol):
    """Optional detector capability: process only chosen tiles (track-before-detect, SPEC §6).

    The runner calls ``select_tiles`` before ``detect`` with the tracker's priorities (if the
    tracker offers them) and passes the returned mask in ``FrameInputs.tile_mask`` to both the
    detector and the tracker.
    """

    def select_tiles(self, inputs: FrameInputs, priorities: NDArray[np.float64]) -> NDArray[np.bool_] | None:
        """The ``(20, 32)`` tiles to process this frame, or ``None`` for all."""


@runtime_checkable
class PrioritisingTracker(Protocol):
    """Optional tracker capability: how much detecting each tile would be worth next frame."""

    def detection_priorities(self) -> NDArray[np.float64]:
        """``(20, 32)`` tile scores (higher = more worth detecting), in the latest frame's coordinates."""
