"""``python run.py mode=persistence`` end to end, and its fitted.yaml feeding ``tracker.calibration``."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from framework.config import REPO_ROOT
from plugins.trackers.pdfmht.params import PDFMHTParams
from plugins.trackers.pdfmht.tracker import apply_calibration


def test_mode_persistence_writes_a_report_pdfmht_can_load(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "run.py", "mode=persistence", 'dataset.scenes=["0:100-153"]',
                           f"results_dir={tmp_path}", "progress=false"], cwd=REPO_ROOT, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    out = tmp_path / "persistence" / "pointrcnn_custom"
    for name in ("summary.md", "fitted.yaml", "stats.json", "persistence.png"):
        assert (out / name).is_file(), name
    params = apply_calibration(PDFMHTParams(), out / "fitted.yaml")
    assert 0 < params.detectability_timestep_ratio <= 1 and 0.5 <= params.detectability_steady_state < 1
