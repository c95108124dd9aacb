"""Reproduction of the PointRCNN block of the paper's Table II: the gaps between PDFMHT, its ablations and AB3DMOT.

Tolerances are the ones the project committed to (issue 3): the *gaps* must reproduce, because our
PointRCNN detections are not the paper's (see data/PROVENANCE.md), so absolute MOTAs can shift.
Paper: PDFMHT 86.6, w/o detectability 86.4, w/o genuity 81.4, AB3DMOT 82.5.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from framework.evaluation.prepare import EvalParams
from framework.kitti.layout import default_root
from framework.runner import RunSettings, run

pytestmark = pytest.mark.reproduction


def mota(tmp_path: Path, tracker: dict) -> float:
    settings = RunSettings(detector={"name": "pointrcnn", "path": str(default_root() / "detections" / "pointrcnn")},
                           tracker=tracker, dataset_root=default_root(), scenes="paper", eval=EvalParams(),
                           output_dir=tmp_path, progress=False)
    return run(settings)["mota"]


@pytest.fixture(scope="module")
def block(tmp_path_factory: pytest.TempPathFactory) -> dict[str, float]:
    runs = {
        "pdfmht": {"name": "pdfmht"},
        "no_detectability": {"name": "pdfmht", "detectability": False},
        "no_genuity": {"name": "pdfmht", "genuity": False},
        "ab3dmot": {"name": "ab3dmot", "preset": "2019"},
    }
    return {key: mota(tmp_path_factory.mktemp(key), tracker) for key, tracker in runs.items()}


def test_pdfmht_beats_ab3dmot_by_at_least_two_points(block: dict[str, float]) -> None:
    # Paper gap +4.1; we require at least +2.0 (issue 3).
    assert block["pdfmht"] - block["ab3dmot"] >= 2.0


def test_genuity_is_worth_at_least_two_points(block: dict[str, float]) -> None:
    # Paper gap +5.2; we require at least +2.0.
    assert block["pdfmht"] - block["no_genuity"] >= 2.0


def test_detectability_changes_little_with_a_strong_detector(block: dict[str, float]) -> None:
    # Paper gap +0.2 ("not shown to impact this tracker and detector"); we require |gap| ≤ 1.5.
    assert abs(block["pdfmht"] - block["no_detectability"]) <= 1.5
