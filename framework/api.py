"""The public plugin API: everything a detector, tracker, mode or metric plugin needs, in one module.

A plugin is any module (or object) with functions named like the hook specifications below and
decorated with :data:`hookimpl`. It is found through the ``persistbench`` entry-point group of
its distribution's ``pyproject.toml``; the built-ins are found the same way, through our own
``pyproject.toml``, whose entry points name the plugin packages ``plugins.detectors`` and
``plugins.trackers`` (every module of them with hooks is a plugin, so a new built-in is one file;
:mod:`framework.plugins` loads them).

Example, a whole third-party detector plugin::

    from framework.api import DetectorSpec, hookimpl

    @hookimpl
    def persistbench_detectors():
        return [DetectorSpec(name="lidarnet", factory=LidarNet, params=LidarNetParams,
                             summary="my lidar detector")]

plus ``[project.entry-points.persistbench] lidarnet = "lidarnet_plugin"`` in its pyproject.

What lives here:

* the hook markers (:data:`hookimpl`) and the hook specifications
  (:func:`persistbench_detectors`, :func:`persistbench_trackers`, :func:`persistbench_modes`,
  :func:`persistbench_metrics`);
* the roles: :class:`Detector`, :class:`Tracker` and the optional capabilities
  :class:`TileSelectingDetector`, :class:`PrioritisingTracker` (DESIGN §3.2);
* the specs a plugin returns: :class:`DetectorSpec`, :class:`TrackerSpec`, :class:`ModeSpec`
  (and the :class:`ModeContext` a mode is called with), :class:`MetricSpec` (and the :class:`MetricInputs`
  a metric is computed from);
* re-exported from the framework: the per-frame records (:class:`Boxes`, :class:`Detections`,
  :class:`TrackEstimates`, :class:`FrameInputs`, :class:`SequenceInfo`, :class:`Calibration`,
  :class:`GroundTruth`, ...), :func:`param` (a params field with its valid range), the errors a
  plugin raises (:class:`InputError`, :class:`ConfigError`) and the helpers plugins share
  (:func:`record_input`, :func:`record_path`, :func:`concatenate_batches`, :func:`future_motion`,
  :func:`move_boxes`, :func:`positive_score`, :func:`wrap_angle`).

The runner calls, per sequence, ``start_sequence(info)`` once and then, per frame,
``detect(inputs)`` followed by ``step(inputs, batches)``.
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
import pluggy
from numpy.typing import NDArray

from framework.errors import ConfigError, InputError, PersistBenchError
from framework.evaluation.metrics.base import MetricInputs, MetricSpec
from framework.ground_truth import CAR, DONTCARE, VAN, GroundTruth
from framework.inputs import record_input, record_path
from framework.tracking.common import concatenate_batches, future_motion, move_boxes, positive_score
from framework.types import (
    RECT_TO_BEV,
    Boxes,
    Calibration,
    Detections,
    FloatArray,
    FrameInputs,
    SequenceInfo,
    TrackEstimates,
    wrap_angle,
)
from framework.validation import param, validate_plugin_config

__all__ = [
    "CAR", "DONTCARE", "PROJECT", "RECT_TO_BEV", "VAN", "Boxes", "Calibration", "ConfigError", "Detections",
    "Detector", "DetectorSpec", "FloatArray", "FrameInputs", "GroundTruth", "InputError", "MetricInputs", "MetricSpec",
    "ModeContext", "ModeSpec",
    "PersistBenchError", "PluginSpec", "PrioritisingTracker", "SequenceInfo", "TileSelectingDetector",
    "TrackEstimates", "Tracker", "TrackerSpec", "concatenate_batches", "future_motion", "hookimpl", "hookspec",
    "move_boxes", "param", "persistbench_detectors", "persistbench_metrics", "persistbench_modes",
    "persistbench_trackers",
    "positive_score", "record_input", "record_path", "wrap_angle",
]

#: The pluggy project name, which is also the entry-point group.
PROJECT = "persistbench"
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


# --- roles -------------------------------------------------------------------------------------


class Detector(ABC):
    """Turns one frame's inputs into detection batches.

    They are small ABCs (DESIGN §3.2) so that a plugin missing a method fails when it is built,
    not halfway through a sequence.

    Attributes
    ----------
    provenance
        One line naming what the detections are made of, shown beside every result
        (e.g. ``"real PointRCNN detections (AB3DMOT's saved outputs)"``). Stand-ins must say so.
    is_stand_in
        True when the detections are not the real detector's (simulated lidar, mono3d from 2D).
    cacheable
        True promises that a scene's detections depend only on the detector's settings, the frame
        inputs (sweeps, calibration, poses, the scene's seed) and the files it reads — never on the
        tracker or on earlier runs — so the runner may store them and serve another run with the same
        settings on the same inputs (:mod:`framework.detection_cache`). False (the default) always runs
        :meth:`detect`. Worth it for slow detectors; a detector that subselects tiles from the tracker's
        priorities must say False.
    """

    provenance: str = "unknown"
    is_stand_in: bool = False
    cacheable: bool = False

    def start_sequence(self, info: SequenceInfo) -> None:  # noqa: B027 - optional hook
        """Prepare for a new sequence (load files, reset state). Default: nothing."""

    def probability_cutoffs(self) -> dict[str, tuple[float, str | None]]:
        """Settings that only drop the detections of probability ≤ their value, as the last step of
        :meth:`detect`: setting path within ``detector.*`` → (this detector's value, the sensor of the batches
        it cuts, or None for every batch). Default: none.

        Declaring one is a promise that the detections at value ``t`` are, in order and bit for bit, those
        at 0 with the rows of probability ≤ ``t`` removed. A cacheable detector then computes each scene
        once for every value (:mod:`framework.probability_cuts`).
        """
        return {}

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


# --- specs -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PluginSpec:
    """A named, documented factory of detectors or trackers.

    Attributes
    ----------
    name
        User-facing and stable: ``detector=<name>`` / ``tracker=<name>``.
    factory
        Called with one ``params`` instance; returns the detector or tracker.
    params
        A dataclass type: the schema and defaults of the plugin's config keys.
    summary
        One line for listings and error messages.
    inputs
        The inputs the plugin reads besides labels, calibration and ego poses (today only
        ``"lidar"``, the sweeps): a fixed set, or a function of the plugin's ``params`` instance
        for a plugin whose needs depend on its settings (PDFMHT reads lidar only with
        ``visibility=lidar``). Ask with :meth:`requires`.
    """

    name: str
    factory: Callable[[Any], Any]
    params: type
    summary: str = ""
    inputs: frozenset[str] | Callable[[Any], Iterable[str]] = field(default_factory=frozenset)

    def __post_init__(self) -> None:
        if not dataclasses.is_dataclass(self.params):
            raise ConfigError(f"plugin {self.name!r}: params must be a dataclass type, got {self.params!r}")

    def make_params(self, values: Mapping[str, Any]) -> Any:
        """An instance of :attr:`params` from config values (keys it has no field for, e.g. ``name``, are left out)."""
        known = {f.name for f in dataclasses.fields(self.params)}
        return self.params(**{k: v for k, v in values.items() if k in known})

    def requires(self, params: Any) -> frozenset[str]:
        """The inputs (e.g. ``{"lidar"}``) the plugin needs when built with ``params``.

        Why the plugin answers and not the runner: only the plugin knows which of its settings
        read which input, so the runner asks every plugin of a run (:func:`framework.runner.needs_lidar`)
        instead of knowing plugin keys. ``params`` is an instance of :attr:`params`
        (:meth:`make_params` makes one from config values).
        """
        return frozenset(self.inputs(params) if callable(self.inputs) else self.inputs)

    def build(self, values: dict[str, Any]) -> Any:
        """Build the plugin from config values (unknown keys and values outside a declared range fail in one line)."""
        known = {f.name for f in dataclasses.fields(self.params)}
        unknown = sorted(set(values) - known - {"name"})
        if unknown:
            raise ConfigError(f"{self.name}: unknown config key(s) {unknown}; known: {sorted(known)}")
        validate_plugin_config(self, values, "detector" if isinstance(self, DetectorSpec) else "tracker")
        return self.factory(self.make_params(values))


class DetectorSpec(PluginSpec):
    """A detector plugin (see :class:`PluginSpec`)."""


class TrackerSpec(PluginSpec):
    """A tracker plugin (see :class:`PluginSpec`)."""


@dataclass(frozen=True)
class ModeContext:
    """What a mode gets besides the composed config.

    Attributes
    ----------
    registry
        The :class:`framework.plugins.Registry` of this run (to build a detector or tracker by name).
    overrides
        The command-line overrides of this job (``hydra.overrides.task``).
    output_dir
        The job's output directory (Hydra's ``runtime.output_dir``).
    """

    registry: Any
    overrides: tuple[str, ...] = ()
    output_dir: Path = Path(".")


@dataclass(frozen=True)
class ModeSpec:
    """A command of ``run.py``: ``mode=<name>`` calls ``run(cfg, context)``.

    ``run`` returns ``None`` (done) or an exit status (``python run.py`` exits with it). It raises
    :class:`ConfigError` / :class:`InputError` for a bad value, shown as one line.
    """

    name: str
    run: Callable[[Any, ModeContext], int | None]
    summary: str = ""


# --- hook specifications -----------------------------------------------------------------------


@hookspec
def persistbench_detectors() -> list[DetectorSpec]:
    """Return the detectors this plugin provides.

    Each :class:`DetectorSpec` names a user-facing, stable ``name`` (what ``detector=<name>``
    selects), a ``factory`` called with an instance of ``params`` (a dataclass giving the schema
    and defaults of ``detector.*`` config keys), a one-line ``summary`` and the ``inputs`` it reads
    (``frozenset({"lidar"})``, or a function of its params instance returning one;
    :meth:`PluginSpec.requires`).
    """


@hookspec
def persistbench_trackers() -> list[TrackerSpec]:
    """Return the trackers this plugin provides (see :func:`persistbench_detectors`)."""


@hookspec
def persistbench_modes() -> list[ModeSpec]:
    """Return the ``run.py`` modes (commands) this plugin provides, e.g. a detector's own check."""


@hookspec
def persistbench_metrics() -> list[MetricSpec]:
    """Return the metrics this plugin adds to every run's ``metrics.json``.

    Each :class:`MetricSpec` is computed from the evaluation's shared :class:`MetricInputs` (the same matches
    and threshold as the paper's MOTA) and declares the keys it writes; a name or key the framework already
    has fails when the metrics are collected (:func:`framework.evaluation.metrics.registry.metric_registry`).
    """
