"""Every registered plugin honours the plugin contract (:mod:`framework.testing`), and a plugin fault
raises :class:`framework.errors.PluginError` naming the plugin.

The plugins come from the registry (``tests/conftest.py`` parametrizes ``detector_name`` and
``tracker_name``), so a new built-in is checked without editing a list. A few frames each: the
lidar plugins (VoxelJones, sparse lidar, fusion) read the real sweeps of scene 0000.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from framework.api import Detector, Tracker
from framework.errors import InputError, PersistBenchError, PluginError, RecordError
from framework.kitti.layout import KittiTrackingRoot, default_root
from framework.plugins import DetectorSpec, TrackerSpec
from framework.runner import load_scene, run_scene
from framework.testing import ContractError, check_detector, check_tracker
from framework.types import Boxes, Detections, FrameInputs, TrackEstimates


def test_every_detector_honours_the_contract(registry: Any, plugin_values: Callable, detector_name: str) -> None:
    check_detector(registry.get("detector", detector_name), plugin_values("detector", detector_name), frames=3)


def test_every_tracker_honours_the_contract(registry: Any, plugin_values: Callable, tracker_name: str) -> None:
    check_tracker(registry.get("tracker", tracker_name), plugin_values("tracker", tracker_name), frames=6)


# --- the suite catches broken plugins -------------------------------------------------------------


@dataclasses.dataclass
class NoParams:
    pass


class DuplicateIds(Tracker):
    """Reports two estimates with the same id at every frame (the record refuses them inside step)."""

    def __init__(self, params: NoParams) -> None:
        pass

    def step(self, inputs: FrameInputs, detections: Any) -> TrackEstimates:
        return TrackEstimates(inputs.frame, np.array([1, 1]), Boxes(np.tile([10.0, 0, 0, 2, 1], (2, 1))),
                              np.array([0.5, 0.5]))


class WrongHorizon(Tracker):
    def __init__(self, params: NoParams) -> None:
        pass

    def step(self, inputs: FrameInputs, detections: Any) -> TrackEstimates:
        box = Boxes(np.array([[10.0, 0, 0, 2, 1]]))
        return TrackEstimates(inputs.frame, np.array([1]), box, np.array([0.5]), {inputs.horizon + 1: box})


class Forgetful(Tracker):
    """Ids keep counting across sequences: start_sequence does not forget."""

    def __init__(self, params: NoParams) -> None:
        self.next = 0

    def step(self, inputs: FrameInputs, detections: Any) -> TrackEstimates:
        self.next += 1
        return TrackEstimates(inputs.frame, np.array([self.next]), Boxes(np.array([[10.0, 0, 0, 2, 1]])),
                              np.array([0.5]))


class ZeroProbability(Detector):
    provenance = "test"

    def __init__(self, params: NoParams) -> None:
        pass

    def detect(self, inputs: FrameInputs) -> Detections:
        return Detections(inputs.frame, Boxes(np.array([[10.0, 0, 0, 2, 1]])), np.array([1.0]), np.array([0.0]),
                          np.eye(5)[None], "test")


class Random(Detector):
    provenance = "test"

    def __init__(self, params: NoParams) -> None:
        self.rng = np.random.default_rng()

    def detect(self, inputs: FrameInputs) -> Detections:
        return Detections(inputs.frame, Boxes(np.array([[self.rng.uniform(5, 30), 0, 0, 2, 1]])), np.array([1.0]),
                          np.array([0.5]), np.eye(5)[None], "test")


class ReturnsDict(Detector):
    provenance = "test"

    def __init__(self, params: NoParams) -> None:
        pass

    def detect(self, inputs: FrameInputs) -> Any:
        return {"frame": inputs.frame}


@pytest.mark.parametrize("factory, rule", [
    (DuplicateIds, "step runs on real frames (empty ones included) and builds valid records"),  # the record
    (WrongHorizon, "predictions only at inputs.horizon"),
    (Forgetful, "start_sequence forgets every track"),
])
def test_the_suite_names_the_tracker_and_the_rule(factory: type, rule: str) -> None:
    with pytest.raises(ContractError, match="^tracker 'broken': breaks rule '" + re.escape(rule)) as caught:
        check_tracker(TrackerSpec(name="broken", factory=factory, params=NoParams), frames=4)
    assert isinstance(caught.value, AssertionError) and caught.value.rule.startswith(rule)


@pytest.mark.parametrize("factory, rule", [
    (ZeroProbability, "detection probabilities lie in (0, 1]"),
    (Random, "two detectors built from the same values detect the same"),
    (ReturnsDict, "detect returns Detections or a sequence of them"),
])
def test_the_suite_names_the_detector_and_the_rule(factory: type, rule: str) -> None:
    with pytest.raises(ContractError, match="^detector 'broken': breaks rule '" + re.escape(rule)):
        check_detector(DetectorSpec(name="broken", factory=factory, params=NoParams), frames=2)


# --- the runner raises PluginError --------------------------------------------------------------


def _scene_run(detector: Detector, tracker: Tracker, horizon: int = 10) -> list[TrackEstimates]:
    scene = load_scene(KittiTrackingRoot(default_root()), 0, 0, 4, 0)
    return run_scene(detector, tracker, scene.info, 0, 4, horizon, detector_name="det", tracker_name="trk")[0]


def test_runner_names_a_tracker_returning_duplicate_ids() -> None:
    with pytest.raises(PluginError, match=r"^tracker 'trk': frame 0: track ids are not unique$") as caught:
        _scene_run(ZeroProbability(NoParams()), DuplicateIds(NoParams()))
    assert isinstance(caught.value, PersistBenchError) and not isinstance(caught.value, InputError)
    assert (caught.value.kind, caught.value.name) == ("tracker", "trk")


def test_runner_names_a_detector_returning_no_detections() -> None:
    with pytest.raises(PluginError, match=r"^detector 'det': detect returned dict at frame 0"):
        _scene_run(ReturnsDict(NoParams()), Forgetful(NoParams()))


def test_runner_names_a_tracker_predicting_at_another_horizon() -> None:
    with pytest.raises(PluginError, match=r"^tracker 'trk': frame 0: predictions at horizon\(s\) \[11\]"):
        _scene_run(ZeroProbability(NoParams()), WrongHorizon(NoParams()))


def test_runner_names_a_tracker_returning_another_frame() -> None:
    class Late(Forgetful):
        def step(self, inputs: FrameInputs, detections: Any) -> TrackEstimates:
            return TrackEstimates.empty(inputs.frame + 1)

    with pytest.raises(PluginError, match=r"^tracker 'trk': step returned estimates for frame 1 at frame 0$"):
        _scene_run(ZeroProbability(NoParams()), Late(NoParams()))


def test_runner_names_the_plugin_whose_record_is_inconsistent() -> None:
    """A record's error (RecordError) is the fault of the plugin that built the record."""
    class Raising(Forgetful):
        def step(self, inputs: FrameInputs, detections: Any) -> TrackEstimates:
            raise RecordError("box 2 has NaN")

    with pytest.raises(PluginError, match=r"^tracker 'trk': frame 0: box 2 has NaN$"):
        _scene_run(ZeroProbability(NoParams()), Raising(NoParams()))


def test_runner_lets_an_error_naming_a_file_through() -> None:
    class Reading(Forgetful):
        def step(self, inputs: FrameInputs, detections: Any) -> TrackEstimates:
            raise InputError("/data/dets.txt", "a number", line=3)

    with pytest.raises(InputError, match=r"^/data/dets.txt:3: a number$"):
        _scene_run(ZeroProbability(NoParams()), Reading(NoParams()))


def test_a_broken_tracker_is_one_line_on_the_command_line(tmp_path: Any) -> None:
    """``python run.py`` with the ``none`` tracker swapped for one returning duplicate ids: one line naming it."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    script = f"""
import dataclasses, sys
import numpy as np
sys.path.insert(0, {str(repo)!r})
sys.argv = ["run.py", "tracker=none", "dataset.scenes=[\\"0:0-5\\"]", "progress=false",
            "hydra.run.dir={tmp_path / 'run'}"]
import run
from framework.api import Tracker
from framework.types import Boxes, TrackEstimates

class DuplicateIds(Tracker):
    def __init__(self, params):
        pass
    def step(self, inputs, detections):
        return TrackEstimates(inputs.frame, np.array([1, 1]), Boxes(np.tile([10.0, 0, 0, 2, 1], (2, 1))),
                              np.array([0.5, 0.5]))

run.REGISTRY.trackers["none"] = dataclasses.replace(run.REGISTRY.trackers["none"], factory=DuplicateIds)
run.main()
"""
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=tmp_path,
                            timeout=300, env={**os.environ, "MPLBACKEND": "Agg", "HYDRA_FULL_ERROR": "0"})
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode == 2, result.stderr
    assert lines == ["error: tracker 'none': frame 0: track ids are not unique"], result.stderr



def test_an_input_error_must_name_a_file() -> None:
    """InputError names the file at fault; an error without one is another type (framework/errors.py)."""
    with pytest.raises(TypeError, match="names the file at fault"):
        InputError(None, "a number")  # type: ignore[arg-type]
    assert str(InputError("/data/dets.txt", "a number")) == "/data/dets.txt: a number"


def test_the_runner_checks_a_trusted_record_at_the_plugin_boundary() -> None:
    """A built-in may skip the constructor's checks (``trusted``); the runner's boundary check still names it."""
    class TrustedDuplicates(Forgetful):
        def step(self, inputs: FrameInputs, detections: Any) -> TrackEstimates:
            bev = np.array([[10.0, 0, 0, 2, 1], [12.0, 0, 0, 2, 1]])
            return TrackEstimates.trusted(inputs.frame, np.array([4, 4]), Boxes.trusted(bev), np.array([0.5, 0.5]))

    with pytest.raises(PluginError, match=r"^tracker 'trk': frame 0: track ids are not unique$"):
        _scene_run(ZeroProbability(NoParams()), TrustedDuplicates(NoParams()))
