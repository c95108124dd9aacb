"""``results/report/index.html`` (framework.reports.html, .animation): what the page shows, built from a real run,
and that it loads in a real headless browser (Debian's Chromium) with every image found.

The real run is one short scene (frames 100-153 of sequence 0000, AB3DMOT on the embedded PointRCNN
detections), made once per module through the same config, runner and ``mode=report`` code as ``python run.py``, so the
page is tested on what a user gets.
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import re
import shutil
import subprocess
from pathlib import Path
from urllib.parse import unquote

import pytest
from hydra import compose, initialize_config_dir

from framework.config import CONF_DIR, register_configs
from framework.errors import ConfigError
from framework.reports import html as page
from framework.reports.animation import AnimationOptions, animate_run, chosen_scene

FIXTURES = Path(__file__).with_name("fixtures")
#: A fast animation for tests: a few frames at a low resolution.
QUICK = AnimationOptions(max_frames=6, dpi=30)
BROWSER_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]


@pytest.fixture(scope="module")
def real_results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A results folder with one finished real run (53 frames) and its report (6 animated frames).

    Made in this process, as ``python run.py`` would (same config composition, runner and mode), so the
    evaluation's compiled kernels are shared with the rest of the suite.
    """
    from framework.config import settings_from_config
    from framework.modes import report_mode
    from framework.plugins import build_registry
    from framework.runner import execute, plan_run

    results = tmp_path_factory.mktemp("report") / "results"
    registry = build_registry()
    register_configs(registry)
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        run_cfg = compose("config", overrides=["tracker=ab3dmot", "dataset.scenes=[0:100-153]", "progress=false",
                                               f"results_dir={results}"])
        report_cfg = compose("config", overrides=["mode=report", f"results_dir={results}", "report.max_frames=6",
                                                  "report.dpi=30"])
    execute(plan_run(settings_from_config(run_cfg, results / "runs" / "pointrcnn" / "ab3dmot", ""), registry))
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        report_mode(report_cfg, None)
    assert "report page ->" in printed.getvalue(), printed.getvalue()
    assert re.search(r"animation 1/1 .*: [\d.]+ s", printed.getvalue()), printed.getvalue()
    return results


def _the_run(results: Path) -> tuple[Path, dict]:
    (metrics_path,) = [p for p in results.rglob("metrics.json") if "report" not in p.parts]
    return metrics_path.parent, json.loads(metrics_path.read_text())


def _fixture_metrics() -> dict:
    return json.loads((FIXTURES / "metrics_per_scene.json").read_text())


def test_the_page_shows_the_runs_metrics_figure_and_animation(real_results: Path) -> None:
    text = (real_results / "report" / "index.html").read_text()
    run_dir, metrics = _the_run(real_results)
    assert "Every run</h2>" in text and "ab3dmot" in text
    assert f"{metrics['mota']:.1f}" in text and f"{metrics['hota']:.1f}" in text
    assert "real PointRCNN detections" in text and "STAND-IN</span>" not in text
    gifs = list((run_dir / "animation").glob("bev_0000_*.gif"))
    assert len(gifs) == 1 and "Grey dashed: the saved detections" in text
    sources = re.findall(r'src="([^"]+)"', text)
    assert any(s.endswith("four_panel.png") for s in sources) and any(s.endswith(".gif") for s in sources)
    for source in sources:  # relative links only, each to an existing file (the page works from file://)
        assert not re.match(r"[a-z]+:|/", source), source
        assert (real_results / "report" / unquote(source)).resolve().is_file(), source


def test_an_animation_is_reused_until_an_input_changes(real_results: Path, tmp_path: Path) -> None:
    run_dir, metrics = _the_run(real_results)
    copied = tmp_path / "run"
    shutil.copytree(run_dir, copied, ignore=shutil.ignore_patterns("animation"))
    first = animate_run(copied, metrics, QUICK)
    again = animate_run(copied, metrics, QUICK)
    assert not first.cached and again.cached and again.path == first.path
    from PIL import Image

    with Image.open(first.path) as gif:
        assert gif.n_frames == QUICK.max_frames and first.frames == (100, 105)
    estimates = copied / "estimates" / "0000.txt"
    estimates.write_text("".join(estimates.read_text().splitlines(keepends=True)[:-1]))
    changed = animate_run(copied, metrics, QUICK)
    assert not changed.cached and changed.path != first.path and not first.path.exists()


def test_a_detector_without_saved_detections_says_so(real_results: Path, tmp_path: Path) -> None:
    run_dir, metrics = _the_run(real_results)
    shutil.copytree(run_dir, tmp_path / "run", ignore=shutil.ignore_patterns("animation"))
    other = copy.deepcopy(metrics)
    other["detector"] = "voxeljones"
    other["config"]["detector"] = {"name": "voxeljones"}
    animation = animate_run(tmp_path / "run", other, AnimationOptions(max_frames=2, dpi=30))
    assert "Detections not shown (voxeljones has no saved detections on disk)" in animation.caption


def test_per_scene_results_are_a_table_and_older_runs_say_they_have_none() -> None:
    metrics = _fixture_metrics()
    table = page.per_scene_html(metrics)
    assert table.count("<tr>") == 1 + len(metrics["per_scene"])
    assert "<td>0002</td><td class=text>0-232</td><td>1432</td><td>88.4</td>" in table
    older = page.per_scene_html({**metrics, "per_scene": {"fp": [1], "fn": [2]}})  # the per-unit counts of old runs
    assert page.NO_PER_SCENE in older and page.NO_PER_SCENE in page.per_scene_html({})


def test_stand_in_runs_are_marked_and_a_scene_the_run_lacks_is_a_note(tmp_path: Path) -> None:
    metrics = _fixture_metrics()
    run_dir = tmp_path / "results" / "runs" / "voxeljones" / "pdfmht"
    run_dir.mkdir(parents=True)
    (run_dir / "metrics.json").write_text(json.dumps(metrics))
    out = page.write_html_report(tmp_path / "results", AnimationOptions(scene=5), echo=lambda line: None)
    text = out.read_text()
    assert '<tr class="standin">' in text and "[STAND-IN]" in text and 'class="badge">STAND-IN' in text
    assert "No animation: report.scene=5: the run has 2 scene(s)" in text
    assert "No paper table yet" in text and "<td>0002</td>" in text


def test_the_scene_index_and_report_keys_are_checked() -> None:
    from omegaconf import OmegaConf

    assert chosen_scene({"scenes": [[0, 0, 153], [2, 0, 232]]}, -1) == (2, 0, 232)
    with pytest.raises(ConfigError, match=r"report\.scene=2"):
        chosen_scene({"scenes": [[0, 0, 153], [2, 0, 232]]}, 2)
    for key, value in (("max_frames", 0), ("dpi", "high"), ("animate", "yes"), ("scene", True)):
        cfg = OmegaConf.create({"results_dir": "unused", "report": {key: value}})
        with pytest.raises(ConfigError, match=rf"report\.{key} must be"):
            page.report_from_config(cfg)


def test_markdown_tables_escape_text_and_mark_stand_in_rows() -> None:
    text = "# Title\n\nSome `code` & <b>\n\n| a | data |\n|---|---|\n| 1 | sim [stand-in] |\n| 2 | real |\n"
    out = page.markdown_html(text)
    assert "<h2>Title</h2>" in out and "<code>code</code> &amp; &lt;b&gt;" in out
    assert '<tr class="standin"><td>1</td>' in out and "<tr><td>2</td>" in out


@pytest.mark.skipif(shutil.which("chromium") is None,
                    reason="no chromium on PATH (Debian: apt-get install -y chromium) to load the report page in")
def test_the_page_loads_in_headless_chromium_with_every_image(real_results: Path, tmp_path: Path) -> None:
    index = real_results / "report" / "index.html"
    common = [shutil.which("chromium"), *BROWSER_FLAGS, "--virtual-time-budget=5000"]
    dom = subprocess.run([*common, f"--user-data-dir={tmp_path / 'profile1'}", "--dump-dom", index.as_uri()],
                         capture_output=True, text=True, timeout=120, check=True).stdout
    n_images = len(re.findall(r"<img ", index.read_text()))
    assert n_images >= 2 and f'data-images="{n_images}/{n_images}"' in dom, dom[:500]
    assert not re.search(r"<html[^>]*data-errors", dom) and "Every run</h2>" in dom and "ab3dmot" in dom
    shot = tmp_path / "page.png"
    subprocess.run([*common, f"--user-data-dir={tmp_path / 'profile2'}", "--window-size=1280,1600",
                    f"--screenshot={shot}", index.as_uri()], capture_output=True, timeout=120, check=True)
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 10_000
