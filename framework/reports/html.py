"""``results/report/index.html``: one static page with every result, written by ``python run.py mode=report``.

Why a page: the markdown tables say how trackers rank, but a researcher who wants to know *why* one failed
needs the per-scene numbers, the figures and a look at the scene side by side. The page is plain HTML with
relative links (no server, opens from ``file://``, can be zipped with the results), and it is built from the
same readers as ``table.md`` (:func:`framework.reports.tables.build_table`), so its numbers and provenance
labels are the table's: a stand-in result is marked wherever it is shown.

A few lines of script only check, once the page has loaded, that every image was found; the result is
written into the page (``data-images`` on ``<body>``) so a headless browser test can read it.
"""

from __future__ import annotations

import html
import math
import os
import re
from collections.abc import Callable
from pathlib import Path
from urllib.parse import quote

import pandas as pd

from framework.errors import ConfigError, PersistBenchError
from framework.io import atomic_write_text
from framework.reports.animation import Animation, AnimationOptions, animate_run
from framework.reports.tables import build_table, collect_runs

#: Columns of the page's run table: (header, table.csv column).
RUN_COLUMNS = [("detector", "detector"), ("tracker", "tracker"), ("row / variant", "row"), ("MOTA", "mota"),
               ("MOTP", "motp"), ("HOTA", "hota"), ("IDF1", "idf1"), ("IDS (CLEAR)", "clear_id_switches"),
               ("IDS (paper)", "id_switches"), ("n_gt", "n_gt"), ("threshold", "threshold"), ("scenes", "scenes"),
               ("data", "data")]
#: Columns of a per-scene table: (header, key of metrics.json["per_scene"][k]).
SCENE_COLUMNS = [("sequence", "sequence"), ("frames", None), ("n_gt", "n_gt"), ("MOTA", "mota"), ("MOTP", "motp"),
                 ("HOTA", "hota"), ("IDF1", "idf1"), ("IDS (CLEAR)", "clear_id_switches"), ("FP", "fp"),
                 ("FN", "fn")]
NO_PER_SCENE = "no per-scene results (older run)"

STYLE = """
body { font-family: sans-serif; margin: 1.5em; color: #222; max-width: 110em; }
table { border-collapse: collapse; margin: 0.5em 0 1em; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 0.2em 0.5em; text-align: right; }
th { background: #eee; } td { white-space: nowrap; } td.text { text-align: left; white-space: normal; }
tr.standin td { background: #fff3cd; }
.badge { background: #b45309; color: white; border-radius: 3px; padding: 0 0.3em; font-size: 0.8em; }
section.run { border-top: 2px solid #ccc; margin-top: 1.5em; }
figure { display: inline-block; margin: 0.5em 1em 0.5em 0; vertical-align: top; }
figcaption { font-size: 0.85em; max-width: 40em; } img.panel { width: 56em; max-width: 100%; }
figure.animation { max-width: 24em; }
div.figures { display: flex; flex-wrap: wrap; align-items: flex-start; }
"""

#: In ``<head>``: any script or resource error while the page loads is written into ``data-errors``.
ERROR_SCRIPT = """
window.addEventListener('error', function (event) {
  var what = event.message || (event.target && (event.target.src || event.target.href)) || 'error';
  document.documentElement.setAttribute('data-errors',
    (document.documentElement.getAttribute('data-errors') || '') + what + '; ');
}, true);
"""

CHECK_SCRIPT = """
window.addEventListener('load', function () {
  var images = Array.prototype.slice.call(document.images);
  var missing = images.filter(function (i) { return !(i.complete && i.naturalWidth > 0); });
  document.body.setAttribute('data-images', (images.length - missing.length) + '/' + images.length);
  if (missing.length) {
    document.getElementById('status').textContent = 'missing images: ' +
      missing.map(function (i) { return i.getAttribute('src'); }).join(', ');
  }
});
"""


def _link(target: Path, report_dir: Path) -> str:
    """A relative URL from the page to ``target`` (percent-encoded: run folders hold ``=``, ``,`` and ``+``)."""
    return quote(Path(os.path.relpath(target, report_dir)).as_posix())


def _cell(value: object, digits: int = 1) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def table_html(headers: list[str], rows: list[list[str]], classes: list[str] | None = None,
               markup: Callable[[str], str] = html.escape) -> str:
    """An HTML table of already formatted cells (made safe by ``markup``); text cells are left-aligned."""
    head = "".join(f"<th>{markup(h)}</th>" for h in headers)
    body = []
    for k, row in enumerate(rows):
        css = f' class="{classes[k]}"' if classes and classes[k] else ""
        cells = "".join(f'<td{"" if _numeric(c) else " class=text"}>{markup(c)}</td>' for c in row)
        body.append(f"<tr{css}>{cells}</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _numeric(text: str) -> bool:
    return bool(re.fullmatch(r"-?[\d.]+( \[.*\])?|", text))


def _inline(text: str) -> str:
    """Escape one markdown line and keep its ``code`` and **bold** marks (the paper table's intro uses them)."""
    out = html.escape(text)
    out = re.sub(r"`([^`]*)`", r"<code>\1</code>", out)
    out = re.sub(r"\*\*([^*]*)\*\*", r"<b>\1</b>", out)
    return re.sub(r"\*([^*]*)\*", r"<i>\1</i>", out)


def markdown_html(text: str) -> str:
    """The markdown subset our reports write (headings, paragraphs, pipe tables) as HTML."""
    out, table = [], []
    for block in re.split(r"\n\s*\n", text.strip()):
        lines = block.splitlines()
        if all(line.startswith("|") for line in lines):
            table = [[c.strip() for c in line.strip().strip("|").split("|")] for line in lines
                     if not re.fullmatch(r"\|(\s*:?-+:?\s*\|)+", line.strip())]
            if table:
                marks = ["standin" if "stand-in" in " ".join(row).lower() else "" for row in table[1:]]
                out.append(table_html(table[0], table[1:], marks, _inline))
        elif lines[0].startswith("#"):
            level = min(len(lines[0]) - len(lines[0].lstrip("#")) + 1, 6)
            out.append(f"<h{level}>{_inline(lines[0].lstrip('#').strip())}</h{level}>")
            if lines[1:]:
                out.append(f"<p>{_inline(' '.join(lines[1:]))}</p>")
        else:
            out.append(f"<p>{_inline(' '.join(lines))}</p>")
    return "\n".join(out)


def is_stand_in(metrics: dict, data_label: str) -> bool:
    """Whether a run's inputs include a stand-in (its data label or metrics.json["data"]["stand_ins"])."""
    return bool((metrics.get("data") or {}).get("stand_ins")) or "stand-in" in data_label.lower()


def scene_records(metrics: dict) -> list[dict] | None:
    """``metrics.json["per_scene"]`` as one dict per scene, or None when the run has no per-scene results.

    Accepts a list of dicts and the column form (a dict of equal-length lists); older runs hold only the
    bootstrap's per-unit counts there (no MOTA per scene), which count as no per-scene results.
    """
    scenes = metrics.get("per_scene")
    needed = {key for _, key in SCENE_COLUMNS if key} | {"first_frame", "end_frame"}
    if isinstance(scenes, dict) and needed <= scenes.keys():
        try:
            scenes = [dict(zip(scenes, row, strict=True)) for row in zip(*scenes.values(), strict=True)]
        except (TypeError, ValueError):
            return None
    if isinstance(scenes, list) and scenes and all(isinstance(s, dict) and needed <= s.keys() for s in scenes):
        return scenes
    return None


def per_scene_html(metrics: dict) -> str:
    """The run's per-scene table, or :data:`NO_PER_SCENE` for a run written before per-scene results."""
    scenes = scene_records(metrics)
    if scenes is None:
        return f"<p><i>{NO_PER_SCENE}</i></p>"
    rows = []
    for s in scenes:
        frames = f"{s.get('first_frame', '')}-{s.get('end_frame', '')}"
        rows.append([frames if key is None else _cell(s.get(key)) for _, key in SCENE_COLUMNS])
        rows[-1][0] = f"{int(s['sequence']):04d}"
    return table_html([h for h, _ in SCENE_COLUMNS], rows)


def _run_rows(table: pd.DataFrame, metrics_of: dict[str, dict]) -> tuple[list[list[str]], list[str]]:
    rows, classes = [], []
    for record in table.to_dict("records"):
        m = metrics_of[record["run_dir"]]
        record["row"] = record["paper_row"] or m.get("row") or record["variant"] or "(default)"
        cells = [_cell(record.get(col), 3 if col == "threshold" else 1) for _, col in RUN_COLUMNS]
        stand_in = is_stand_in(m, record["data"])
        if stand_in and "STAND-IN" not in cells[-1]:
            cells[-1] += " [STAND-IN]"
        rows.append(cells)
        classes.append("standin" if stand_in else "")
    return rows, classes


def _run_section(run_dir: Path, rel: str, m: dict, data_label: str, report_dir: Path,
                 animation: Animation | str | None) -> str:
    """One run: provenance, per-scene table, its figure and its animation."""
    badge = ' <span class="badge">STAND-IN</span>' if is_stand_in(m, data_label) else ""
    title = f"{m['detector']} / {m['tracker']}" + (f" — {m['variant']}" if m.get("variant") else "")
    parts = [f'<section class="run" id="{html.escape(_anchor(rel))}"><h3>{html.escape(title)}{badge}</h3>',
             f"<p>Run folder <code>{html.escape(rel)}</code>. Data: {html.escape(data_label)}</p>",
             "<h4>Per scene</h4>", per_scene_html(m)]
    parts.append('<div class="figures">')
    figure = run_dir / "four_panel.png"
    if figure.is_file():
        parts.append(f'<figure><img class="panel" src="{_link(figure, report_dir)}" alt="four-panel figure">'
                     "<figcaption>The run's four-panel figure.</figcaption></figure>")
    if isinstance(animation, Animation):
        parts.append(f'<figure class="animation"><img src="{_link(animation.path, report_dir)}" '
                     'alt="bird\'s-eye animation">'
                     f"<figcaption>{html.escape(animation.caption)}</figcaption></figure>")
    elif animation:
        parts.append(f"<p><i>No animation: {html.escape(animation)}</i></p>")
    return "\n".join(parts) + "</div></section>"


def _anchor(rel: str) -> str:
    return "run-" + re.sub(r"[^A-Za-z0-9_-]+", "-", rel).strip("-")


def write_html_report(results_dir: Path, options: AnimationOptions | None = None, animate: bool = True,
                      echo: Callable[[str], None] = print) -> Path:
    """Write ``<results_dir>/report/index.html`` (and any animation not cached yet); return its path."""
    results_dir, options = Path(results_dir), options or AnimationOptions()
    report_dir = results_dir / "report"
    runs = collect_runs(results_dir)
    table = build_table(runs, results_dir)
    metrics_of = {_rel(d, results_dir): m for d, m in runs}
    dirs = {_rel(d, results_dir): d for d, _ in runs}
    body = [f"<h1>PersistBench report</h1><p id=status>{len(runs)} finished run(s) under "
            f"<code>{html.escape(str(results_dir))}</code>. MOTA, MOTP, HOTA and IDF1 in percent (CLEAR at BEV "
            "IoU 0.3, each run at its chosen score threshold). Rows marked STAND-IN (shaded) use stand-in "
            "inputs, not the paper's detector or sensor.</p>"]
    body.append('<p>Contents: <a href="#paper-table">paper table</a> · <a href="#figures">figures</a> · '
                '<a href="#runs">every run</a> · <a href="#sections">each run: per-scene results, figure, '
                "animation</a></p>")
    paper = results_dir / "paper_table.md"
    if paper.is_file():
        body.append('<section id="paper-table">' + markdown_html(paper.read_text()) + "</section>")
    else:
        body.append('<p id="paper-table"><i>No paper table yet (python run.py mode=paper_table).</i></p>')
    body.append('<h2 id="figures">Figures</h2>')
    for figure in sorted(results_dir.glob("four_panel_*.png")):
        body.append(f'<figure><img class="panel" src="{_link(figure, report_dir)}" alt="{figure.stem}">'
                    f"<figcaption>{html.escape(figure.name)}</figcaption></figure>")
    rows, classes = _run_rows(table, metrics_of)
    links = [f'<a href="#{_anchor(r)}">{k + 1}</a>' for k, r in enumerate(table["run_dir"])]
    body.append('<h2 id="runs">Every run</h2>' + table_html(["#"] + [h for h, _ in RUN_COLUMNS],
                                                 [[str(k + 1), *r] for k, r in enumerate(rows)], classes))
    body.append('<p id="sections">Run sections: ' + " ".join(links) + "</p>")
    for k, rel in enumerate(table["run_dir"]):
        animation = _animation(dirs[rel], metrics_of[rel], options, echo, f"{k + 1}/{len(table)} {rel}") \
            if animate else "animations switched off (report.animate=false)"
        body.append(_run_section(dirs[rel], rel, metrics_of[rel], table["data"][k], report_dir, animation))
    page = (f"<!DOCTYPE html><html lang=en><head><meta charset=utf-8><title>PersistBench report</title>"
            f"<style>{STYLE}</style><script>{ERROR_SCRIPT}</script></head><body>\n" + "\n".join(body) +
            f"\n<script>{CHECK_SCRIPT}</script></body></html>\n")
    out = report_dir / "index.html"
    atomic_write_text(out, page)
    return out


def _rel(run_dir: Path, results_dir: Path) -> str:
    return str(run_dir.relative_to(results_dir)) if run_dir.is_relative_to(results_dir) else str(run_dir)


def _animation(run_dir: Path, metrics: dict, options: AnimationOptions, echo: Callable[[str], None],
               name: str) -> Animation | str:
    """The run's animation, or why there is none (one run's missing input does not stop the report)."""
    try:
        animation = animate_run(run_dir, metrics, options)
    except PersistBenchError as error:
        echo(f"animation {name}: none ({error})")
        return str(error)
    echo(f"animation {name}: " + ("cached" if animation.cached else f"{animation.seconds:.1f} s"))
    return animation


def report_from_config(cfg: object) -> Path:
    """:func:`write_html_report` with the ``report.*`` keys of the config (each checked, naming its key)."""
    from omegaconf import OmegaConf

    def value(key: str, default: object, kind: type, minimum: int | None = None) -> object:
        got = OmegaConf.select(cfg, f"report.{key}", default=default)
        if not isinstance(got, kind) or isinstance(got, bool) is not (kind is bool) or \
                (minimum is not None and got < minimum):
            wanted = "true or false" if kind is bool else f"an integer >= {minimum}" if minimum is not None \
                else "an integer"
            raise ConfigError(f"report.{key} must be {wanted}, got {got!r}")
        return got

    defaults = AnimationOptions()
    options = AnimationOptions(scene=value("scene", defaults.scene, int),
                               max_frames=value("max_frames", defaults.max_frames, int, 1),
                               dpi=value("dpi", defaults.dpi, int, 10), fps=defaults.fps)
    return write_html_report(Path(OmegaConf.select(cfg, "results_dir", default="results")), options,
                             animate=value("animate", True, bool))
