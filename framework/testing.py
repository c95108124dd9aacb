"""A contract suite for detector and tracker plugins: :func:`check_detector` and :func:`check_tracker`.

Why: the runner trusts a plugin to honour rules that its ABC cannot express (probabilities in
(0, 1], unique ids per frame, predictions at the run's horizon, the same output on a rerun). A
plugin that breaks one produces a wrong result, not an error, unless something checks. These
functions run a plugin on a few real frames of the embedded data (sequence 0000, with its real
velodyne sweeps for a plugin that reads lidar) and raise :class:`ContractError`, naming the plugin
and the rule, at the first rule broken. A third-party author runs them from a test::

    from framework.testing import check_detector, check_tracker
    from my_package.plugin import MY_DETECTOR_SPEC, MY_TRACKER_SPEC

    def test_my_plugins_honour_the_contract():
        check_detector(MY_DETECTOR_SPEC)
        check_tracker(MY_TRACKER_SPEC)

The suite checks behaviour visible from outside only; whether the detections are *good* is the
benchmark's business.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from framework.api import Detector, Tracker
from framework.errors import PersistBenchError, PluginError
from framework.ground_truth import CAR, VAN
from framework.kitti.layout import KittiTrackingRoot, default_root
from framework.runner import Scene, frame_inputs, load_scene, scene_motions
from framework.types import Boxes, Detections, FrameInputs, TrackEstimates
from framework.validation import validate_plugin_config

#: The scene the suite runs on: sequence 0000 of the embedded data (real labels and sweeps).
SEQUENCE = 0


class ContractError(PluginError, AssertionError):
    """A plugin broke a rule of the plugin contract.

    It is an :class:`AssertionError`, so pytest reports it as a failed check, and a
    :class:`PluginError`, so the message reads ``detector 'name': breaks rule "...": detail``.

    Attributes
    ----------
    rule
        The rule broken, as listed in :func:`check_detector` / :func:`check_tracker`.
    """

    def __init__(self, kind: str, name: str, rule: str, detail: str) -> None:
        self.rule = rule
        super().__init__(kind, name, f"breaks rule {rule!r}: {detail}")


class _Checker:
    """Raises :class:`ContractError` for one plugin."""

    def __init__(self, kind: str, name: str) -> None:
        self.kind, self.name = kind, name

    def fail(self, rule: str, detail: str) -> ContractError:
        return ContractError(self.kind, self.name, rule, detail)

    def require(self, ok: bool, rule: str, detail: str) -> None:
        if not ok:
            raise self.fail(rule, detail)

    def call(self, rule: str, function: Any, *args: Any) -> Any:
        """``function(*args)``; a project error or a crash inside it breaks ``rule``."""
        try:
            return function(*args)
        except ContractError:
            raise
        except Exception as error:  # the plugin's own code: any exception is a broken contract
            detail = str(error) if isinstance(error, PersistBenchError) else f"{type(error).__name__}: {error}"
            raise self.fail(rule, detail) from error


def contract_scene(frames: int, first: int = 0, root: str | Path | None = None) -> Scene:
    """Frames ``first .. first + frames - 1`` of sequence 0000 of ``root`` (the embedded data by default)."""
    tree = KittiTrackingRoot(root if root is not None else default_root())
    return load_scene(tree, SEQUENCE, first, first + frames, seed=0)


def _lidar(root: str | Path | None, first: int, end: int, checker: _Checker) -> Any:
    """The real sweeps of the contract scene, or a :class:`ContractError` saying they are missing."""
    from framework.lidar.sources import RealLidar, velodyne_coverage

    tree = Path(root if root is not None else default_root())
    coverage = velodyne_coverage(tree, SEQUENCE, first, end)
    checker.require(coverage.complete, "a plugin that needs lidar gets lidar",
                    f"the contract scene has no real sweeps under {tree}: {coverage.describe()}")
    return RealLidar(tree, [(SEQUENCE, first, end)])


def _values(spec: Any, values: Mapping[str, Any] | None) -> dict[str, Any]:
    return {"name": spec.name, **(values or {})}


def _check_params(spec: Any, values: dict[str, Any], kind: str, checker: _Checker) -> Any:
    """The params dataclass builds with its defaults and the values validate."""
    rule = "the params dataclass builds with its defaults and validates"
    checker.require(dataclasses.is_dataclass(spec.params), rule, f"params {spec.params!r} is not a dataclass")
    checker.call(rule, spec.params)
    checker.call(rule, validate_plugin_config, spec, values, kind)
    params = checker.call(rule, spec.make_params, values)
    needs = checker.call("requires(params) is a set of input names", spec.requires, params)
    checker.require(all(isinstance(x, str) for x in needs), "requires(params) is a set of input names",
                    f"got {sorted(map(repr, needs))}")
    return params


def _build(spec: Any, values: dict[str, Any], interface: type, checker: _Checker) -> Any:
    plugin = checker.call("build returns the plugin", spec.build, dict(values))
    checker.require(isinstance(plugin, interface), f"build returns a {interface.__name__}",
                    f"got {type(plugin).__name__}")
    return plugin


def _frames_inputs(scene: Scene, first: int, end: int, horizon: int, lidar: Any) -> list[FrameInputs]:
    motions = scene_motions(scene.info, first)
    return [frame_inputs(scene.info, frame, first, horizon, motions, lidar) for frame in range(first, end)]


def _detect_all(detector: Detector, scene: Scene, inputs: list[FrameInputs],
                checker: _Checker) -> list[tuple[Detections, ...]]:
    checker.call("start_sequence accepts the sequence info", detector.start_sequence, scene.info)
    out = []
    for frame_in in inputs:
        result = checker.call("detect runs on real frames and builds valid records", detector.detect, frame_in)
        if isinstance(result, Detections):
            batches: tuple = (result,)
        else:
            checker.require(isinstance(result, Sequence) and not isinstance(result, str),
                            "detect returns Detections or a sequence of them",
                            f"frame {frame_in.frame}: got {type(result).__name__}")
            batches = tuple(result)
        for batch in batches:
            checker.require(isinstance(batch, Detections), "detect returns Detections or a sequence of them",
                            f"frame {frame_in.frame}: a batch is {type(batch).__name__}")
            _check_batch(batch, frame_in.frame, checker)
        out.append(batches)
    return out


def _check_batch(batch: Detections, frame: int, checker: _Checker) -> None:
    checker.require(batch.frame == frame, "a batch belongs to the frame asked for",
                    f"frame {frame}: batch of frame {batch.frame}")
    checker.require(isinstance(batch.sensor, str), "a batch names its sensor",
                    f"frame {frame}: sensor {batch.sensor!r}")
    for name, array in (("boxes", batch.boxes.bev), ("score", batch.score), ("probability", batch.probability),
                        ("covariance", batch.covariance)):
        checker.require(bool(np.isfinite(array).all()), "detections are finite", f"frame {frame}: {name}")
    checker.require(bool(((batch.probability > 0) & (batch.probability <= 1)).all()),
                    "detection probabilities lie in (0, 1]",
                    f"frame {frame}: probabilities from {np.min(batch.probability, initial=np.inf):.3g} to "
                    f"{np.max(batch.probability, initial=-np.inf):.3g}")
    cov = batch.covariance
    checker.require(bool(np.allclose(cov, np.swapaxes(cov, 1, 2), rtol=1e-9, atol=1e-12)),
                    "detection covariances are symmetric", f"frame {frame}")
    checker.require(bool((np.diagonal(cov, axis1=1, axis2=2) >= 0).all()),
                    "detection covariances have non-negative variances", f"frame {frame}")


def _same_batches(a: Sequence[tuple[Detections, ...]], b: Sequence[tuple[Detections, ...]]) -> str | None:
    """Where two runs' detections first differ, or None."""
    for frame_a, frame_b in zip(a, b, strict=True):
        if len(frame_a) != len(frame_b):
            return f"frame {frame_a[0].frame if frame_a else '?'}: {len(frame_a)} vs {len(frame_b)} batches"
        for x, y in zip(frame_a, frame_b, strict=True):
            fields = {"boxes": (x.boxes.bev, y.boxes.bev), "z": (x.boxes.z, y.boxes.z),
                      "half_height": (x.boxes.half_height, y.boxes.half_height), "score": (x.score, y.score),
                      "probability": (x.probability, y.probability), "covariance": (x.covariance, y.covariance)}
            for name, (u, v) in fields.items():
                if (u is None) != (v is None) or (u is not None and not np.array_equal(u, v)):
                    return f"frame {x.frame}, sensor {x.sensor!r}: {name}"
            if x.sensor != y.sensor or set(x.extras) != set(y.extras) or any(
                    not np.array_equal(x.extras[k], y.extras[k]) for k in x.extras):
                return f"frame {x.frame}, sensor {x.sensor!r}: sensor or extras"
    return None


def _prepare(kind: str, spec: Any, values: Mapping[str, Any] | None, frames: int, first: int,
             root: str | Path | None, horizon: int) -> tuple[_Checker, dict[str, Any], Scene, list[FrameInputs]]:
    """The checker, the validated values, the scene and its frame inputs (lidar only if the plugin requires it)."""
    checker = _Checker(kind, spec.name)
    values = _values(spec, values)
    params = _check_params(spec, values, kind, checker)
    end = first + frames
    lidar = _lidar(root, first, end, checker) if "lidar" in spec.requires(params) else None
    scene = contract_scene(frames, first, root)
    return checker, values, scene, _frames_inputs(scene, first, end, horizon, lidar)


def check_detector(spec: Any, values: Mapping[str, Any] | None = None, frames: int = 3, first: int = 0,
                   root: str | Path | None = None) -> None:
    """Run detector ``spec`` (a :class:`framework.plugins.DetectorSpec`) through the contract.

    Rules, checked in this order on frames ``first .. first + frames - 1`` of sequence 0000:

    * the params dataclass builds with its defaults, and ``values`` (config values without
      ``name``; the defaults when None) validate (:func:`framework.validation.validate_plugin_config`);
      ``requires(params)`` is a set of input names;
    * ``build`` returns a :class:`framework.api.Detector` with a one-line ``provenance``;
    * a detector that requires ``"lidar"`` gets the real sweeps of the scene (and one that does
      not gets none, so it must not read them);
    * ``detect`` returns Detections or a sequence of them, each of the frame asked for, with
      finite values, probabilities in (0, 1] and symmetric covariances with non-negative variances;
    * two detectors built from the same values give identical detections (determinism).

    Raises :class:`ContractError` at the first rule broken (also when a lidar plugin finds no real
    sweeps of the scene under ``root``); returns None when all hold.
    """
    checker, values, scene, inputs = _prepare("detector", spec, values, frames, first, root, 0)
    runs = []
    for _ in range(2):
        detector = _build(spec, values, Detector, checker)
        provenance = getattr(detector, "provenance", None)
        checker.require(isinstance(provenance, str) and bool(provenance) and "\n" not in provenance,
                        "provenance is one non-empty line", f"got {provenance!r}")
        checker.require(isinstance(getattr(detector, "is_stand_in", None), bool), "is_stand_in is a bool",
                        f"got {getattr(detector, 'is_stand_in', None)!r}")
        runs.append(_detect_all(detector, scene, inputs, checker))
    where = _same_batches(*runs)
    checker.require(where is None, "two detectors built from the same values detect the same",
                    f"first difference at {where}")


def contract_detections(scene: Scene, first: int, end: int, empty: Sequence[int] = ()) -> list[list[Detections]]:
    """Detections for a tracker's check: the scene's labelled cars and vans, one batch a frame.

    Why labels and not a detector plugin: a tracker's contract must not depend on another plugin.
    Frames in ``empty`` get an empty batch (a frame without detections must be handled), and the
    frame after the first gets no batch at all (a detector may return an empty sequence).
    """
    out = []
    for frame in range(first, end):
        truth = scene.labels.get(frame)
        if frame in empty or truth is None:
            out.append([Detections.empty(frame, "contract")])
            continue
        rows = np.flatnonzero(np.isin(truth.category, (CAR, VAN)))
        boxes = truth.boxes.take(rows)
        n = len(rows)
        score = np.linspace(0.9, 0.5, n) if n else np.zeros(0)
        covariance = np.tile(np.diag([0.25, 0.25, 0.05, 0.1, 0.05]), (n, 1, 1))
        out.append([Detections(frame, Boxes(boxes.bev, boxes.z, boxes.half_height), score * 10, score, covariance,
                               "contract")])
    if end - first > 2:
        out[1] = []
    return out


def _track_all(tracker: Tracker, scene: Scene, inputs: list[FrameInputs], detections: list[list[Detections]],
               checker: _Checker) -> list[TrackEstimates]:
    checker.call("start_sequence accepts the sequence info", tracker.start_sequence, scene.info)
    out = []
    for frame_in, batches in zip(inputs, detections, strict=True):
        est = checker.call("step runs on real frames (empty ones included) and builds valid records",
                           tracker.step, frame_in, batches)
        _check_estimates(est, frame_in, checker)
        out.append(est)
    return out


def _check_estimates(est: Any, frame_in: FrameInputs, checker: _Checker) -> None:
    frame = frame_in.frame
    checker.require(isinstance(est, TrackEstimates), "step returns TrackEstimates",
                    f"frame {frame}: got {type(est).__name__}")
    checker.require(est.frame == frame, "estimates belong to the frame stepped", f"frame {frame}: got {est.frame}")
    checker.require(est.track_id.dtype == np.int64, "track ids are int64", f"frame {frame}: {est.track_id.dtype}")
    checker.require(len(np.unique(est.track_id)) == len(est), "track ids are unique within a frame",
                    f"frame {frame}: {est.track_id.tolist()}")
    checker.require(bool(np.isfinite(est.boxes.bev).all()), "estimated boxes are finite", f"frame {frame}")
    checker.require(bool(((est.score > 0) & (est.score <= 1)).all()), "estimate scores lie in (0, 1]",
                    f"frame {frame}")
    expected = set() if frame_in.horizon == 0 else {frame_in.horizon}
    checker.require(not est.predicted or set(est.predicted) == expected,
                    "predictions only at inputs.horizon",
                    f"frame {frame}: horizon {frame_in.horizon}, predictions at {sorted(est.predicted)}")
    for horizon, boxes in est.predicted.items():
        checker.require(bool(np.isfinite(boxes.bev).all()), "predicted boxes are finite",
                        f"frame {frame}, horizon {horizon}")


def _same_estimates(a: Sequence[TrackEstimates], b: Sequence[TrackEstimates]) -> str | None:
    """Where two runs' estimates first differ, or None."""
    for x, y in zip(a, b, strict=True):
        if not (np.array_equal(x.track_id, y.track_id) and np.array_equal(x.boxes.bev, y.boxes.bev)
                and np.array_equal(x.score, y.score) and set(x.predicted) == set(y.predicted)
                and all(np.array_equal(x.predicted[h].bev, y.predicted[h].bev) for h in x.predicted)):
            return f"frame {x.frame}"
    return None


def check_tracker(spec: Any, values: Mapping[str, Any] | None = None, frames: int = 6, first: int = 0,
                  horizon: int = 10, root: str | Path | None = None) -> None:
    """Run tracker ``spec`` (a :class:`framework.plugins.TrackerSpec`) through the contract.

    The detections are the scene's labelled cars and vans (:func:`contract_detections`), with an
    empty batch at the third frame and no batch at all at the second. Rules, in this order:

    * the params dataclass builds with its defaults and ``values`` validate; ``requires(params)``
      is a set of input names; a tracker that requires ``"lidar"`` gets the real sweeps;
    * ``build`` returns a :class:`framework.api.Tracker`;
    * after ``start_sequence``, ``step`` returns per frame TrackEstimates of that frame with int64
      ids unique within the frame, finite boxes, scores in (0, 1], and predictions, if any, only
      at ``inputs.horizon`` (none at horizon 0), finite;
    * two fresh trackers give identical estimates (determinism), and a tracker started again on
      the same sequence repeats its first run (``start_sequence`` forgets every track).

    Raises :class:`ContractError` at the first rule broken; returns None when all hold.
    """
    checker, values, scene, inputs = _prepare("tracker", spec, values, frames, first, root, horizon)
    end = first + frames
    detections = contract_detections(scene, first, end, empty=(first + 2,))
    first_tracker = _build(spec, values, Tracker, checker)
    runs = [_track_all(first_tracker, scene, inputs, detections, checker),
            _track_all(_build(spec, values, Tracker, checker), scene, inputs, detections, checker)]
    where = _same_estimates(*runs)
    checker.require(where is None, "two fresh trackers give the same estimates", f"first difference at {where}")
    again = _track_all(first_tracker, scene, inputs, detections, checker)
    where = _same_estimates(runs[0], again)
    checker.require(where is None, "start_sequence forgets every track (a restarted tracker repeats itself)",
                    f"first difference at {where}")
    # Horizon 0 (no prediction panel): _check_estimates then requires no predictions at all.
    _track_all(_build(spec, values, Tracker, checker), scene, [dataclasses.replace(i, horizon=0) for i in inputs],
               detections, checker)
