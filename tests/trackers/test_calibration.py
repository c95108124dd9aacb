"""tracker.calibration: fitted detectability and false-object survival from mode=persistence (issue 8)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from framework.errors import InputError
from framework.types import Boxes, Detections, FrameInputs
from plugins.trackers.pdfmht.params import PDFMHTParams
from plugins.trackers.pdfmht.tracker import PDFMHT, apply_calibration

FITTED = """\
# fitted by python run.py mode=persistence detector=pointrcnn dataset.scenes=train
detectability_steady_state: 0.93
detectability_timestep_ratio: 0.4
false_survival: 0.8
source: {detector: pointrcnn, scenes: train}
"""


def test_calibration_file_replaces_the_three_fitted_keys(tmp_path: Path) -> None:
    path = tmp_path / "fitted.yaml"
    path.write_text(FITTED)
    tracker = PDFMHT(PDFMHTParams(calibration=str(path)))
    p = tracker.params
    assert (p.detectability_steady_state, p.detectability_timestep_ratio, p.false_survival) == (0.93, 0.4, 0.8)
    assert p.survival == PDFMHTParams().survival  # nothing else moves


@pytest.mark.parametrize("text, message", [
    ("genuity: false\n", "only detectability"),
    ("false_survival: 1.5\n", "false_survival must be a number in"),
    ("false_survival: [1\n", "YAML mapping"),
    ("- 1\n", "YAML mapping"),
])
def test_bad_calibration_files_fail_in_one_line_naming_the_file(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "fitted.yaml"
    path.write_text(text)
    with pytest.raises(InputError, match=message) as info:
        apply_calibration(PDFMHTParams(), path)
    assert "fitted.yaml" in str(info.value) and "\n" not in str(info.value)
    with pytest.raises(InputError, match="not found"):
        apply_calibration(PDFMHTParams(), tmp_path / "absent.yaml")


def _genuity_after(frames: int, **params) -> float:
    """Genuity of a static object detected every frame with probability 0.5."""
    tracker = PDFMHT(PDFMHTParams(**params))
    for f in range(frames):
        det = Detections(f, Boxes(np.array([[15.0, 1.0, 0.0, 2.0, 0.9]])), np.array([0.5]), np.array([0.5]),
                         np.diag([0.16, 0.16, 0.04, 0.25, 0.06])[None], "pointrcnn")
        tracker.step(FrameInputs(f, np.eye(4), np.zeros((0, 4, 4))), [det])
    return float(tracker.slots.genuity[tracker.slots.alive].max())


def test_short_lived_false_objects_make_survivors_genuine() -> None:
    same = _genuity_after(10)
    assert same == pytest.approx(_genuity_after(10, false_survival=0.997))  # equal survivals: the authors' model
    assert _genuity_after(10, false_survival=0.8) > same + 0.1  # a false object rarely lasts 10 frames


def test_false_survival_keeps_the_probability_of_a_genuine_object() -> None:
    """Prediction moves mass between "exists" and "genuine", never out of P(exists ∧ genuine) beyond survival."""
    for fs in (0.997, 0.6):
        tracker = PDFMHT(PDFMHTParams(false_survival=fs))
        det = Detections(0, Boxes(np.array([[15.0, 1.0, 0.0, 2.0, 0.9]])), np.array([0.5]), np.array([0.5]),
                         np.diag([0.16, 0.16, 0.04, 0.25, 0.06])[None], "pointrcnn")
        tracker.step(FrameInputs(0, np.eye(4), np.zeros((0, 4, 4))), [det])
        slot = np.flatnonzero(tracker.slots.alive)[0]
        before = tracker.slots.exist[slot] * tracker.slots.genuity[slot]
        tracker.rules.predict(tracker.slots)
        after = tracker.slots.exist[slot] * tracker.slots.genuity[slot]
        assert after == pytest.approx(before * tracker.params.survival, rel=1e-9)
