"""The four-panel figure tells variants apart: names, colours, MOTA in the legend, CLEAR switches, no predictions."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest

from framework.reports.names import run_name, short_name
from framework.reports.plots import PALETTE, draw_four_panel
from framework.reports.row_names import row_names


def _curves(mota_peak: float, switches: float, clear: bool = True) -> pd.DataFrame:
    recall = np.linspace(0.3, 0.9, 50)
    frame = pd.DataFrame({"threshold": np.linspace(1, 0, 50), "recall": recall, "precision": 1.0 - 0.2 * recall,
                          "close_fit_recall": 0.8 * recall, "id_switches": np.zeros(50, int),
                          "mota": mota_peak - (recall - 0.8) ** 2})
    if clear:
        frame["clear_id_switches"] = np.where(np.arange(50) % 5 == 0, np.round(switches * recall), np.nan)
    return frame


def _prediction() -> pd.DataFrame:
    return pd.DataFrame({"threshold": [0.9, 0.5], "recall": [0.5, 0.7], "precision": [0.9, 0.8]})


@pytest.fixture
def figure():
    fig = draw_four_panel({"PointRCNN / PDFMHT": (_curves(0.877, 30), _prediction()),
                           "PointRCNN / AB3DMOT": (_curves(0.840, 22), None),
                           "no tracking": (_curves(0.01, 7500), _prediction())}, title="t")
    yield fig
    plt.close(fig)


def test_legend_has_names_with_mota_and_distinct_styles(figure) -> None:
    texts = [t.get_text() for t in figure.legends[0].get_texts()]
    assert texts == ["PointRCNN / PDFMHT — MOTA 87.7", "PointRCNN / AB3DMOT — MOTA 84.0", "no tracking — MOTA 1.0"]
    lines = [ln for ln in figure.axes[0].get_lines() if ln.get_label().startswith(("Point", "no"))]
    assert [ln.get_color() for ln in lines] == list(PALETTE[:3])
    assert len({ln.get_linestyle() for ln in lines}) == 3
    assert "Dots: each variant's best-MOTA operating point" in figure._suptitle.get_text()


def test_panel_three_is_clear_switches_on_a_linear_axis_from_zero(figure) -> None:
    ax = figure.axes[2]
    assert ax.get_ylabel() == "CLEAR ID switches" and ax.get_yscale() == "linear"
    low, high = ax.get_ylim()
    assert low == 0 and 25 <= high < 100  # the trackers' tens are readable; the baseline is off scale, named
    ticks = [t for t in ax.get_yticks() if low <= t <= high]
    assert all(float(t).is_integer() for t in ticks) and len(ticks) >= 3
    assert any("off scale: no tracking (up to" in t.get_text() for t in ax.texts)


def test_panel_four_says_which_tracker_has_no_predictions(figure) -> None:
    assert [t.get_text() for t in figure.axes[3].texts] == ["no predictions:\nPointRCNN / AB3DMOT"]
    fig = draw_four_panel({"x": (_curves(0.5, 3, clear=False), None)})
    assert [t.get_text() for t in fig.axes[3].texts] == ["no predictions"]
    assert len(fig.axes[2].get_lines()) == 2  # an older run without the CLEAR column: the paper count, and its dot
    plt.close(fig)


def test_paper_rows_get_their_names_and_other_runs_short_ones() -> None:
    rows = row_names()
    assert run_name({"detector": "pointrcnn", "tracker": "pdfmht", "variant": ""}, rows=rows) == "PointRCNN / PDFMHT"
    assert run_name({"detector": "pointrcnn", "tracker": "pdfmht", "variant": "detectability=false"}, rows=rows) == \
        "PointRCNN / w/o Detectability"
    assert run_name({"detector": "pointrcnn", "tracker": "pdfmht", "variant": "detectability=false,genuity=false"},
                    rows=rows) == "PDFMHT w/o detectability, genuity"
    # a run started with +row=<name> is named from its row file, without the settings lookup
    assert run_name({"detector": "pointrcnn", "tracker": "pdfmht", "variant": "genuity=false",
                     "row": "pointrcnn-wo_genuity"}) == "PointRCNN / w/o Genuity, cutoff 0.15 (authors' note)"
    assert run_name({"detector": "pointrcnn", "tracker": "pdfmht", "variant": "genuity=false"}) == \
        "PDFMHT w/o genuity"
    assert run_name({"detector": "voxeljones", "tracker": "pdfmht", "variant": "hypotheses=10"},
                    with_detector=True) == "Voxel Jones / PDFMHT hypotheses 10"
    assert short_name("ab3dmot", "dataset.scenes=['0','3'],preset=2022") == \
        "AB3DMOT dataset.scenes ['0','3']; preset 2022"
