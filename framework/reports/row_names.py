"""Paper row names by run settings: which ``conf/row`` row a run is, for the report's figure legends.

Apart from :mod:`framework.reports.names` because finding a row from settings needs :mod:`framework.rows` (and
through it the config and the runner), which the runner itself must not import.
"""

from __future__ import annotations

import functools


@functools.cache
def row_names() -> dict[tuple[str, str, str], str]:
    """(detector, tracker, run-directory variant) → paper row name, for every row of ``conf/row``.

    Empty when the rows cannot be read: a legend then falls back to the short name and never fails a report.
    """
    from framework.rows import row_configs, row_variant

    try:
        return {(r.detector, r.tracker, row_variant(r)): r.paper_row for r in row_configs() if r.paper_row}
    except Exception:  # a legend falls back to the short name
        return {}


__all__ = ["row_names"]
