"""The runner's checks at the plugin boundary: what a detector or a tracker returned, checked once per frame.

Why in one place: a detector returning a dict or a batch of another frame would otherwise fail inside a
tracker, with a message about the tracker's code; a record built by a plugin with ``trusted`` (no checks)
is checked here, so built-ins pay for one check per frame and third-party plugins get the same guarantees.
A fault raises :class:`~framework.errors.PluginError` naming the plugin and the frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from framework.errors import PluginError, RecordError
from framework.types import Detections, TrackEstimates


def detection_batches(result: Detections | Sequence[Detections]) -> tuple[Detections, ...]:
    if isinstance(result, Detections):
        return (result,)
    return tuple(result)


def checked_batches(result: Any, frame: int, name: str) -> tuple[Detections, ...]:
    """``Detector.detect``'s result as a tuple of batches, or a :class:`PluginError` naming detector ``name``.

    Why here: a detector returning a dict or a batch of another frame would otherwise fail inside
    a tracker, with a message about the tracker's code. Each batch's values are checked here once
    (:meth:`Detections.check`, no copy), because a built-in may have built it with ``Detections.trusted``.
    """
    if isinstance(result, Detections):
        return (result,)
    if not isinstance(result, Sequence) or isinstance(result, str):
        raise PluginError("detector", name, f"detect returned {type(result).__name__} at frame {frame}; expected "
                                            "Detections or a sequence of Detections")
    for batch in result:
        if not isinstance(batch, Detections):
            raise PluginError("detector", name, f"detect returned a sequence holding {type(batch).__name__} at "
                                                f"frame {frame}; expected Detections")
        if batch.frame != frame:
            raise PluginError("detector", name, f"detect returned a batch of frame {batch.frame} at frame {frame}")
        _checked_record(batch, "detector", name, frame)
    return tuple(result)


def _checked_record(record: Detections | TrackEstimates, kind: str, name: str, frame: int) -> None:
    """``record.check()`` at the plugin boundary, a failure as a :class:`PluginError` naming the plugin."""
    try:
        record.check()
    except RecordError as error:
        raise plugin_fault(error, kind, name, frame) from error


def checked_estimates(est: Any, frame: int, horizon: int, name: str) -> TrackEstimates:
    """``Tracker.step``'s result, or a :class:`PluginError` naming tracker ``name``.

    Checks the record's values once (:meth:`TrackEstimates.check`: a built-in may have built it with
    ``TrackEstimates.trusted``; the optional per-row image boxes ``bbox2d`` included, since they go
    straight into the KITTI text output), its type, its frame, and that predictions are keyed by the run's
    horizon (``FrameInputs.horizon``; a prediction at any other horizon would be dropped silently by
    the evaluation, leaving an empty prediction panel).
    """
    if not isinstance(est, TrackEstimates):
        raise PluginError("tracker", name, f"step returned {type(est).__name__} at frame {frame}; "
                                           "expected TrackEstimates")
    _checked_record(est, "tracker", name, frame)
    if est.frame != frame:
        raise PluginError("tracker", name, f"step returned estimates for frame {est.frame} at frame {frame}")
    if est.predicted and set(est.predicted) != {horizon}:
        raise PluginError("tracker", name, f"frame {frame}: predictions at horizon(s) {sorted(est.predicted)}, "
                                           f"but the run's horizon is {horizon} (FrameInputs.horizon; "
                                           f"{'no predictions' if horizon == 0 else 'predicted[horizon]'} expected)")
    return est


def plugin_fault(error: RecordError, kind: str, name: str, frame: int) -> PluginError:
    """A :class:`RecordError` raised inside a plugin's call, as the plugin's fault.

    A record built by a plugin (duplicate track ids, NaN in a box) raises :class:`RecordError` from
    :mod:`framework.types`, which knows no plugin; the runner does, so it re-raises that as a
    :class:`PluginError` naming the plugin and the frame. An error naming a file (a plugin reading a
    malformed detection file) is the file's fault and passes through unchanged.
    """
    where = f"frame {frame}: "
    problem = str(error)
    return PluginError(kind, name, problem if problem.startswith(where) else where + problem)
