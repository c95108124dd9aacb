"""``python run.py tracker=<name> --help``: every key with its default, its range and what it means."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys

from framework.cli_help import page_for
from framework.config import CONF_DIR, REPO_ROOT
from framework.param_help import field_docs, plugin_keys
from framework.plugins import build_registry
from framework.validation import describe_range, rules

REGISTRY = build_registry()


def test_every_key_of_every_plugin_is_listed_with_its_declared_range() -> None:
    for kind, table in (("detector", REGISTRY.detectors), ("tracker", REGISTRY.trackers)):
        for name, spec in table.items():
            items = {item.key: item for item in plugin_keys(spec, kind, CONF_DIR)}
            assert list(items) == [f"{kind}.{f.name}" for f in dataclasses.fields(spec.params)], name
            for field_name, rule in rules(spec.params).items():
                assert items[f"{kind}.{field_name}"].range == describe_range(rule)


def test_pdfmht_defaults_and_explanations_come_from_its_params_dataclass() -> None:
    items = {i.key: i for i in plugin_keys(REGISTRY.trackers["pdfmht"], "tracker", CONF_DIR)}
    assert items["tracker.genuity"].default == "true"
    assert items["tracker.genuity"].doc.startswith("model persistent false positives (genuity)")
    assert items["tracker.survival"].default == "0.997" and items["tracker.survival"].range == \
        "a finite number in (0, 1]"
    assert items["tracker.calibration"].doc.startswith("fitted.yaml of mode=persistence")  # the comment above
    assert "per √s for x, y" in items["tracker.process_noise"].doc  # the "#: ^" line below
    assert "memory and time grow" in items["tracker.hypotheses"].doc  # param(doc=...)
    docs = field_docs(REGISTRY.trackers["pdfmht"].params)
    assert "--- ablations" not in " ".join(docs.values())  # plain section comments are not explanations


def test_ab3dmot_shows_the_presets_values_not_a_bare_null() -> None:
    spec = REGISTRY.trackers["ab3dmot"]
    items = {i.key: i for i in plugin_keys(spec, "tracker", CONF_DIR)}
    assert items["tracker.threshold"].default == "null (= 0.1 from the preset)"
    assert items["tracker.min_hits"].default == "null (= 3 from the preset)"
    assert items["tracker.metric"].doc.startswith("iou_3d, giou_3d or dist_3d")  # its numpy Attributes section
    page = page_for(["tracker=ab3dmot", "tracker.preset=2022"], REGISTRY, CONF_DIR)
    assert "tracker.threshold=null (= -0.2 from the preset)" in page and "tracker.preset='2022'" in page


def test_a_yaml_value_is_the_default_shown() -> None:
    items = {i.key: i for i in plugin_keys(REGISTRY.detectors["pointrcnn"], "detector", CONF_DIR)}
    assert items["detector.path"].default == "${dataset.root}/detections/pointrcnn"  # conf/detector/pointrcnn.yaml


def test_run_py_prints_the_chosen_plugins_pages_and_the_overview_otherwise() -> None:
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, "run.py", "detector=pointrcnn", "tracker=pdfmht", "--help"],
                          cwd=REPO_ROOT, capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("detector pointrcnn: ") and "\ntracker pdfmht: " in proc.stdout
    assert "  tracker.gate_sigma=4.0    [a finite number > 0]\n" in proc.stdout
    assert "schema" not in proc.stdout and "tracker.name" not in proc.stdout  # internal keys stay hidden
    assert page_for(["--help"], REGISTRY, CONF_DIR).startswith("PersistBench:")


def test_a_misspelt_plugin_before_help_is_the_one_line_error() -> None:
    proc = subprocess.run([sys.executable, "run.py", "tracker=pdfmt", "--help"], cwd=REPO_ROOT, capture_output=True,
                          text=True, timeout=120, env={**os.environ, "MPLBACKEND": "Agg"})
    assert proc.returncode == 2 and proc.stdout == ""
    available = ", ".join(sorted(REGISTRY.table("tracker")))  # an installed plugin package adds its trackers
    assert proc.stderr.strip() == f"error: unknown tracker 'pdfmt'; available trackers: {available}"
