"""``python run.py --help``: every mode, plugin and preset, without Hydra's slow group listing."""

from __future__ import annotations

import os
import subprocess
import sys

from framework.cli_help import help_text
from framework.config import CONF_DIR, REPO_ROOT
from framework.plugins import build_registry


def test_the_page_lists_every_mode_plugin_and_preset():
    registry = build_registry()
    text = help_text(registry, CONF_DIR)
    for table in (registry.modes, registry.detectors, registry.trackers):
        for name, spec in table.items():
            assert any(line.split()[:1] == [name] and spec.summary in line for line in text.splitlines()), name
    for preset in (CONF_DIR / "experiment").glob("*.yaml"):
        assert f"  {preset.stem} " in text
    assert "+experiment=" in text and "schema" not in text  # no internal config groups


def test_run_py_help_exits_0_and_hydra_help_stays_available():
    env = {**os.environ, "MPLBACKEND": "Agg"}
    for flag in ("--help", "-h"):
        proc = subprocess.run([sys.executable, "run.py", flag], cwd=REPO_ROOT, capture_output=True, text=True,
                              timeout=120, env=env)
        assert proc.returncode == 0 and proc.stdout.startswith("PersistBench:"), proc.stderr
    proc = subprocess.run([sys.executable, "run.py", "--hydra-help"], cwd=REPO_ROOT, capture_output=True, text=True,
                          timeout=120, env=env)
    assert proc.returncode == 0 and "Hydra" in proc.stdout
