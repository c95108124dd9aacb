"""Report how many fuzz cases ran per parser (the counter lives in ``fuzz_support.CASES``)."""

from __future__ import annotations

import pytest


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    from fuzz_support import CASES, ERRORS

    if not CASES:
        return
    terminalreporter.section("fuzz cases per parser")
    terminalreporter.write_line("  cases  errors  parser (errors: the project's one-line error; the rest parsed)")
    for parser, count in sorted(CASES.items()):
        terminalreporter.write_line(f"{count:7d} {ERRORS[parser]:7d}  {parser}")
    terminalreporter.write_line(f"{sum(CASES.values()):7d} {sum(ERRORS.values()):7d}  total")
