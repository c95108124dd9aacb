"""Reports mark a run made by other code than the running one (a cached number must be the current code's)."""

from __future__ import annotations

import copy

from framework.identity import current_code_identity
from framework.reports import paper_table, tables


def _metrics(code: dict | None) -> dict:
    return {"detector": "pointrcnn", "tracker": "pdfmht", "mota": 80.0, "scenes": [[0, 0, 10]],
            "data": {"detections": "real PointRCNN", "embedded": True, "stand_ins": []},
            "identity": {"code": code} if code is not None else {}}


def test_a_run_of_the_current_code_is_not_marked() -> None:
    m = _metrics(current_code_identity())
    assert tables.is_current_code(m)
    assert tables.OLDER_CODE not in tables._data_label(m)
    assert tables.OLDER_CODE not in paper_table._data_label(m)


def test_a_run_of_other_sources_or_without_identity_is_marked() -> None:
    other = copy.deepcopy(current_code_identity())
    other["source_sha256"] = "0" * 64
    for m in (_metrics(other), _metrics(None)):
        assert not tables.is_current_code(m)
        assert tables._data_label(m).endswith(tables.OLDER_CODE)
        assert paper_table._data_label(m).endswith(tables.OLDER_CODE)
