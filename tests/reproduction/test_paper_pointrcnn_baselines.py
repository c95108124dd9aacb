"""Reproduction on the paper's scenes with real PointRCNN detections: counts and the AB3DMOT row."""

from __future__ import annotations

from pathlib import Path

import pytest

from framework.evaluation.prepare import EvalParams
from framework.kitti.layout import default_root
from framework.runner import RunSettings, run

pytestmark = pytest.mark.reproduction


def run_tracker(tmp_path: Path, tracker: dict) -> dict:
    settings = RunSettings(detector={"name": "pointrcnn", "path": str(default_root() / "detections" / "pointrcnn")},
                           tracker=tracker, dataset_root=default_root(), scenes="paper", eval=EvalParams(),
                           output_dir=tmp_path / tracker["name"], progress=False)
    return run(settings)


@pytest.fixture(scope="module")
def ab3dmot(tmp_path_factory: pytest.TempPathFactory) -> dict:
    return run_tracker(tmp_path_factory.mktemp("ab3dmot"), {"name": "ab3dmot", "preset": "2019"})


def test_paper_scenes_have_the_papers_annotation_counts(ab3dmot: dict) -> None:
    # Paper §VI: "281 unique vehicles with 8307 total annotations". Exact: same labels, same rules.
    assert ab3dmot["n_gt"] == 8307
    assert ab3dmot["n_vehicles"] == 281


def test_ab3dmot_mota_is_in_the_papers_range(ab3dmot: dict) -> None:
    # Paper: 82.5 with the authors' PointRCNN. Our detections are AB3DMOT's PointRCNN (a different
    # model, possibly trained on drives overlapping these scenes), so the tracker and the evaluation
    # are the same but the input is not. ±3 MOTA points is the band we call "the same regime": wider
    # than run-to-run noise (zero: everything is deterministic), narrower than the 4-point gap the
    # paper reports between AB3DMOT and PDFMHT, so a broken tracker or evaluator cannot pass.
    assert abs(ab3dmot["mota"] - 82.5) <= 3.0


def test_no_tracking_baseline_is_far_worse_than_ab3dmot(ab3dmot: dict, tmp_path: Path) -> None:
    none = run_tracker(tmp_path, {"name": "none"})
    assert none["mota"] < ab3dmot["mota"] - 20
    assert none["id_switches"] > 100 * max(ab3dmot["id_switches"], 1)
    assert none["clear_id_switches"] > 100 * max(ab3dmot["clear_id_switches"], 1)
