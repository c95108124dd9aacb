"""The README's two commands are the ones CI runs."""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def readme_commands() -> list[str]:
    return re.findall(r"```bash\n(.+?)\n```", (REPO / "README.md").read_text())


def test_readme_install_command_is_what_ci_runs() -> None:
    install = readme_commands()[0]
    setup, _, main_job = install.rpartition(" && python run.py")
    assert main_job.startswith(" detector=pointrcnn tracker=")
    assert setup in (REPO / ".ci" / "run").read_text()


def test_readme_test_command_is_what_ci_runs() -> None:
    test_command = readme_commands()[1].removeprefix(". .venv/bin/activate && ")
    ci = (REPO / ".ci" / "run").read_text()
    assert test_command.split(" -q")[0] in ci
