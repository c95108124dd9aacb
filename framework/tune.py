"""``mode=tune``: the detection cutoff of a block of rows, chosen on scenes 10–20 (see :mod:`framework.heldout`).

**Detection cutoff** (``python run.py mode=tune tune.block=<block>``, :func:`tune_block`). For every row of
the block (``conf/row/<block>-*.yaml``: PDFMHT, w/o detectability, w/o genuity, AB3DMOT, ...) and every
cutoff c of ``tune.values``, the row runs on scenes 10–20 with detections of probability ≤ c dropped *in
the detector* (:func:`cutoff_settings`). One cutoff is chosen per block, the argmax of the objective
row's MOTA on scenes 10–20 (ties: the smaller cutoff), and written to ``results/tune/<block>.{md,csv,yaml}``
and to one extra row per base row, ``conf/row/<block>-cutoff_<name>.yaml``, named
"<row>, cutoff c (tuned on 10–20)". The paper's rows stay as they are (w/o genuity keeps the authors'
0.15, and its name says so).

Why the cut goes into the detector for every row: ``tracker.no_genuity_min_probability`` drops, before
anything else in PDFMHT's frame step, the detections with ``probability ≤ c`` — the same probability the
detector computed and already cut at its own ``min_probability`` (0.03 for PointRCNN: keep ``p > 0.03``).
``detector.min_probability = c`` therefore removes exactly the same detections, and does so for any
tracker (AB3DMOT included). A cutoff c below the detector's own cut changes nothing (the detector's cut
stays), so "cutoff c" means: keep ``p > max(c, detector default)`` — cutoff 0 is the paper's "0.03"
reader. The w/o-genuity rows get ``tracker.no_genuity_min_probability=0`` so that the shared detector
cut is their only one. For ``detector=fusion`` the cut is the camera's
(``+detector.camera_params.min_probability``), where the tracker's no-genuity cut applies too.

Why the objective is the w/o-genuity row (``tune.objective=wo_genuity``, the default): the cutoff exists
for that row (the authors' note); tuning it there gives the ablation its best held-out chance, which can
only shrink the paper's claimed gain of genuity — a conservative test of the claim. ``tune.objective=mean``
(the mean MOTA of the block's rows) or a row name (``tune.objective=pointrcnn-pdfmht``) choose otherwise.
The tune table shows every row at every cutoff, so each row's own best is visible too.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pandas as pd
import yaml

from framework.errors import ConfigError, PersistBenchError
from framework.heldout import is_train_run
from framework.io import atomic_write_text
from framework.rows import CONF_ROW, RowConfig, block_rows, default_registry

REPO_ROOT = CONF_ROW.parents[1]
#: ``tune.values`` by default: the no-genuity cutoffs of issue 15 (0 = the detector's own cut only), extended to
#: 0.65 and 0.8 because on PointRCNN the w/o-genuity row still gains at 0.5: a choice at the edge of the grid
#: is not a maximum (PointRCNN's p = min(sigmoid(score − 3), 0.99), so 0.8 drops scores below 4.4).
DEFAULT_VALUES = (0.0, 0.08, 0.15, 0.25, 0.35, 0.5, 0.65, 0.8)
#: ``tune.grid`` choices (:func:`tune_block`).
GRID_KINDS = ("full", "objective")
#: The authors' no-genuity cutoff (``tracker.no_genuity_min_probability`` default; their PointRCNN reader's note).
AUTHORS_CUTOFF = 0.15
#: What a tuned row's name says.
TUNED = "tuned on 10–20"
#: Settings of the tune command passed on to its runs when they differ from their defaults (where the data is,
#: how runs are cached and shown).
PASSED_ON = ("dataset.root", "dataset.lidar", "dataset.lidar_cache", "dataset.detection_cache", "seed", "force",
             "debug")


# ----------------------------------------------------------------------------------------------------
# Cutoffs of rows


def cut_key(row: RowConfig, registry: Any = None) -> tuple[str, float]:
    """The key that drops a row's detections of probability ≤ c, and the detector's own cut (its default).

    Detectors with a ``min_probability`` key (pointrcnn, voxeljones, mono3d, monogrnet: keep ``p >`` it) use it;
    ``fusion`` cuts its camera (``detector.camera_params.min_probability``, a key of the camera plugin that
    ``conf/detector/fusion.yaml`` does not set, so the command line adds it: ``+detector.camera_params...``).
    """
    registry = registry or default_registry()
    spec = registry.get("detector", row.detector)
    fields = {f.name: f for f in dataclasses.fields(spec.params)}
    if "min_probability" in fields:
        return "detector.min_probability", float(spec.params().min_probability)
    if row.detector == "fusion":
        camera = str((row.settings.get("detector") or {}).get("camera", spec.params().camera))
        camera_spec = registry.get("detector", camera)
        return "detector.camera_params.min_probability", float(camera_spec.params().min_probability)
    raise ConfigError(f"detector {row.detector!r} (row {row.name}) has no min_probability key to cut detections at")


def fmt_cutoff(value: float) -> str:
    """``0.5``, ``0.08``, ``0``: the shortest text of a cutoff (names, overrides, YAML)."""
    return f"{float(value):g}"


def cutoff_settings(row: RowConfig, value: float, registry: Any = None) -> dict[str, Any]:
    """The values that apply cutoff ``value`` to ``row`` (besides the row's own), nested as in a row file.

    The detector's cut at ``value`` when it is above the detector's own cut (otherwise the detector's cut
    stays and nothing is added), and for a w/o-genuity row ``tracker.no_genuity_min_probability: 0``: the
    shared detector cut replaces the tracker's own (which drops the same detections, see the module docstring).
    """
    key, default = cut_key(row, registry)
    out: dict[str, Any] = {}
    if float(value) > default:
        node = out
        *parents, leaf = key.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = float(fmt_cutoff(value))
    if row.genuity_off:
        out.setdefault("tracker", {})["no_genuity_min_probability"] = 0
    return out


def cutoff_overrides(row: RowConfig, value: float, registry: Any = None) -> list[str]:
    """:func:`cutoff_settings` as command-line overrides (``detector.min_probability=0.5``)."""
    from framework.config import baseline, overrides_of

    base = baseline(registry or default_registry(), row.detector, row.tracker)
    return overrides_of(cutoff_settings(row, value, registry), base)


def cutoff_label(row: RowConfig, value: float) -> str:
    """``PointRCNN / PDFMHT, cutoff 0.5 (tuned on 10–20)``."""
    return f"{row.paper_row.split(', cutoff')[0]}, cutoff {fmt_cutoff(value)} ({TUNED})"


def cutoff_row_name(row: RowConfig) -> str:
    """``pointrcnn-pdfmht`` → ``pointrcnn-cutoff_pdfmht``."""
    return f"{row.block}-cutoff_{row.name.split('-', 1)[1]}"


def cutoff_row_yaml(row: RowConfig, value: float, source: str, objective: str, registry: Any = None) -> str:
    """The text of ``conf/row/<block>-cutoff_<name>.yaml``: ``row`` with cutoff ``value`` applied."""
    from framework.config import merge_values

    overrides = [*row.overrides, *cutoff_overrides(row, value, registry)]
    values = merge_values(row.settings, cutoff_settings(row, value, registry))
    name, label = cutoff_row_name(row), cutoff_label(row, value)
    body = yaml.safe_dump(values, sort_keys=False, default_flow_style=False, allow_unicode=True) if values else ""
    meta = {"row": {"name": name, "paper_row": label, "data": row.data, "base": row.name,
                    "cutoff": {"value": float(value), "tuned_on": "scenes 10-20 (dataset.scenes=train)",
                               "objective": objective, "source": source}}}
    meta_text = yaml.safe_dump(meta, sort_keys=False, allow_unicode=True, width=1000).rstrip("\n")
    own = ("# The tracker's own no-genuity cutoff is 0: the detector's cut replaces it (the same detections go)."
           if row.genuity_off else "")
    lines = [
        "# @package _global_",
        f"# Not a paper row: \"{row.paper_row.split(', cutoff')[0]}\" ({row.name}) with the detection cutoff chosen on",
        f"# scenes 10-20 (detections of probability <= {fmt_cutoff(value)} dropped), the same cutoff on every row of "
        f"the {row.block} block.",
        own,
        f"# Written by: python run.py mode=tune tune.block={row.block}  ({source}); rerun it to retune, do not edit.",
        f"# Equivalent command line: python run.py detector={row.detector} tracker={row.tracker} "
        + " ".join(overrides),
        "defaults:",
        f"  - override /detector: {row.detector}",
        f"  - override /tracker: {row.tracker}",
        body.rstrip("\n"),
        meta_text,
    ]
    return "\n".join(line for line in lines if line) + "\n"


# --------------------------------------------------------------------------------------------------
# mode=tune


@dataclasses.dataclass(frozen=True)
class TuneJob:
    """One run of the tune grid: a row at a cutoff, on scenes 10–20."""

    row: RowConfig
    value: float
    overrides: tuple[str, ...]  #: the row's overrides and the cutoff's

    def argv(self, results_dir: Path, passed_on: Sequence[str] = ()) -> list[str]:
        """``python run.py detector=… tracker=… <overrides> dataset.scenes=train …``."""
        return [sys.executable, str(REPO_ROOT / "run.py"), f"detector={self.row.detector}",
                f"tracker={self.row.tracker}", *self.overrides, "dataset.scenes=train", f"results_dir={results_dir}",
                "progress=false", *passed_on]


def tune_jobs(rows: Sequence[RowConfig], values: Sequence[float], registry: Any = None) -> list[TuneJob]:
    """Every (row, cutoff) of the grid, row by row."""
    registry = registry or default_registry()
    return [TuneJob(r, float(v), (*r.overrides, *cutoff_overrides(r, v, registry))) for r in rows for v in values]


def run_job(job: TuneJob, results_dir: Path, passed_on: Sequence[str] = ()) -> tuple[Path, dict]:
    """Run (or find cached) one job through ``run.py``, the same path as the command line; its dir and metrics."""
    done = subprocess.run(job.argv(results_dir, passed_on), cwd=REPO_ROOT, capture_output=True, text=True,
                          env={**os.environ, "MPLBACKEND": "Agg"})
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or done.stdout.strip().splitlines() or ["no output"])[-1]
        raise PersistBenchError(f"tune run {' '.join(job.argv(results_dir, passed_on)[2:])} failed: {last}")
    lines = [line for line in done.stdout.splitlines() if " -> " in line]
    if not lines:
        raise PersistBenchError(f"tune run of {job.row.name} at {job.value}: no run directory in its output")
    run_dir = Path(lines[-1].rsplit(" -> ", 1)[1].strip())
    return run_dir, json.loads((run_dir / "metrics.json").read_text())


Runner = Callable[[TuneJob], tuple[Path, dict]]


def run_grid(jobs: Sequence[TuneJob], runner: Runner, n_jobs: int = 1) -> pd.DataFrame:
    """One row per job: the row, the cutoff and the train run's MOTA at its own best threshold on 10–20."""
    def one(job: TuneJob) -> dict:
        run_dir, m = runner(job)
        print(f"tune: {job.row.name} cutoff {fmt_cutoff(job.value)}: MOTA {m['mota']:.2f} on scenes 10-20 "
              f"(threshold {m['threshold']:.3f}) -> {run_dir}", flush=True)
        if not is_train_run(m):
            raise PersistBenchError(f"tune run {run_dir} did not score scenes 10-20 (scenes {m.get('scenes')})")
        return {"row": job.row.name, "paper_row": job.row.paper_row, "value": job.value,
                "overrides": " ".join(job.overrides), "mota": float(m["mota"]), "threshold": float(m["threshold"]),
                "hota": float(m.get("hota", math.nan)), "n_gt": int(m["n_gt"]), "run_dir": str(run_dir)}

    with ThreadPoolExecutor(max_workers=max(1, int(n_jobs))) as pool:  # threads wait on run.py processes
        records = list(pool.map(one, jobs))
    return pd.DataFrame(records, columns=["row", "paper_row", "value", "overrides", "mota", "threshold", "hota",
                                          "n_gt", "run_dir"])


def objective_row(rows: Sequence[RowConfig], objective: str) -> str:
    """The row whose MOTA the cutoff maximises ("mean": the mean over rows)."""
    if objective == "mean":
        return "mean"
    if objective == "wo_genuity":
        found = [r.name for r in rows if r.genuity_off]
        if len(found) != 1:
            raise ConfigError(f"tune.objective=wo_genuity: the block has {len(found)} rows with tracker.genuity=false; "
                              "name a row (tune.objective=<row>) or use tune.objective=mean")
        return found[0]
    if objective not in {r.name for r in rows}:
        raise ConfigError(f"tune.objective={objective!r}: expected wo_genuity, mean or one of "
                          f"{', '.join(r.name for r in rows)}")
    return objective


def choose_cutoff(grid: pd.DataFrame, objective: str) -> tuple[float, pd.Series]:
    """The cutoff maximising the objective's MOTA on scenes 10–20 (ties: the smaller cutoff), and the scores.

    ``objective`` is a row name of ``grid`` or ``"mean"``. Only the train runs of ``grid`` are read.
    """
    if objective == "mean":
        score = grid.groupby("value")["mota"].mean()
    else:
        score = grid[grid["row"] == objective].set_index("value")["mota"]
    if score.empty:
        raise ConfigError(f"no tune runs of {objective!r}")
    score = score.sort_index()
    best = float(score.max())
    return float(min(v for v, s in score.items() if s == best)), score


def tune_markdown(block: str, grid: pd.DataFrame, chosen: float, objective: str, values: Sequence[float],
                  rows_written: Sequence[str]) -> str:
    """``results/tune/<block>.md``: MOTA on scenes 10–20 of every row at every cutoff."""
    columns = [fmt_cutoff(v) for v in values]
    head = ["row", *columns, "its best"]
    lines = [f"# Detection cutoff of the {block} block, chosen on scenes 10–20", "",
             "Every row of the block ran on the training scenes 10–20 (`dataset.scenes=train`, never scored in "
             "the paper's table) with detections of probability ≤ c dropped in the detector, for every cutoff c; "
             "c below the detector's own cut (0.03 for PointRCNN) keeps that cut. Each number is the run's MOTA at "
             "its own best threshold *on scenes 10–20*. Nothing here reads scenes 0–9.", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for _, part in grid.groupby("row", sort=False):
        by_value = part.set_index("value")["mota"]
        best = float(by_value.max())
        own = min(v for v, s in by_value.items() if s == best)
        cells = [str(part["paper_row"].iloc[0]).split(", cutoff")[0]]  # the row with cutoff c, not its own
        for v in values:
            mota = by_value.get(float(v), math.nan)
            text = "" if pd.isna(mota) else f"{mota:.2f}"
            cells.append(f"**{text}**" if float(v) == chosen and text else text)
        cells.append(fmt_cutoff(own) if len(by_value) > 1 else "(run at the choice only)")
        lines.append("| " + " | ".join(cells) + " |")
    if objective == "mean":
        mean = grid.groupby("value")["mota"].mean()
        lines.append("| mean of the rows | " + " | ".join(f"{mean.get(float(v), math.nan):.2f}" for v in values)
                     + f" | {fmt_cutoff(choose_cutoff(grid, 'mean')[0])} |")
    edge = float(chosen) == max(float(v) for v in values)
    lines += ["", f"**Chosen cutoff: {fmt_cutoff(chosen)}** — the argmax of "
              + ("the mean MOTA of the rows" if objective == "mean" else f"`{objective}`'s MOTA")
              + " on scenes 10–20 (ties: the smaller cutoff); bold above. It is applied unchanged to every row of "
              "the block, on scenes 0–9, as the rows named \"…, cutoff "
              f"{fmt_cutoff(chosen)} ({TUNED})\" of `results/paper_table.md`."]
    if edge:
        lines += ["", "The chosen cutoff is the largest value tried: the best may lie beyond it "
                  "(add larger values to `tune.values`)."]
    if rows_written:
        lines += ["", "Rows written: " + ", ".join(f"`{r}`" for r in rows_written) + "."]
    return "\n".join(lines) + "\n"


def tune_block(block: str, results_dir: Path, values: Sequence[float] = DEFAULT_VALUES, objective: str = "wo_genuity",
               runner: Runner | None = None, n_jobs: int = 1, row_dir: Path = CONF_ROW, write_rows: bool = True,
               passed_on: Sequence[str] = (), grid_kind: str = "full") -> dict:
    """``mode=tune``: run the grid, choose the cutoff, write ``results/tune/<block>.*`` and the cutoff rows.

    ``grid_kind`` (``tune.grid``): ``full`` runs every row at every cutoff (the table then shows each row's
    own best too); ``objective`` runs the objective row at every cutoff and the other rows only at the
    chosen one — the same choice (it reads only the objective's runs) for a fraction of the runs, which is
    what makes the lidar blocks affordable (a VoxelJones run on scenes 10–20 is minutes, not seconds).

    ``runner`` runs one :class:`TuneJob` (default: :func:`run_job`, ``python run.py … dataset.scenes=train``,
    cached like every run). Returns the content of ``results/tune/<block>.yaml``.
    """
    values = sorted({float(v) for v in values})
    if not values or any(not 0 <= v < 1 for v in values):
        raise ConfigError(f"tune.values={values}: expected cutoffs in [0, 1)")
    results_dir = Path(results_dir)
    registry = default_registry()
    rows = block_rows(block, row_dir)
    target = objective_row(rows, objective)
    runner = runner or (lambda job: run_job(job, results_dir, passed_on))
    if grid_kind not in GRID_KINDS:
        raise ConfigError(f"tune.grid={grid_kind!r}: expected one of {', '.join(GRID_KINDS)}")
    if grid_kind == "objective" and target != "mean":
        # The choice reads only the objective's runs: sweep it alone, then run the other rows at the choice.
        first = run_grid(tune_jobs([r for r in rows if r.name == target], values, registry), runner, n_jobs)
        chosen, _ = choose_cutoff(first, target)
        rest = run_grid(tune_jobs([r for r in rows if r.name != target], [chosen], registry), runner, n_jobs)
        grid = pd.concat([first, rest], ignore_index=True)
    else:
        grid = run_grid(tune_jobs(rows, values, registry), runner, n_jobs)
        chosen, _ = choose_cutoff(grid, target)

    out_dir = results_dir / "tune"
    source_path = (out_dir / f"{block}.yaml").resolve()
    source = str(source_path.relative_to(REPO_ROOT)) if source_path.is_relative_to(REPO_ROOT) else str(source_path)
    written = []
    if write_rows:
        for row in rows:
            path = Path(row_dir) / f"{cutoff_row_name(row)}.yaml"
            atomic_write_text(path, cutoff_row_yaml(row, chosen, source, target, registry))
            written.append(str(path.relative_to(REPO_ROOT)) if path.is_relative_to(REPO_ROOT) else str(path))
    summary = {
        "block": block, "tuned_on": "scenes 10-20 (dataset.scenes=train)", "values": values, "objective": target,
        "chosen": chosen, "at_edge_of_grid": chosen == max(values),
        "rule": "argmax of the objective's MOTA on scenes 10-20 at each run's own best threshold there; "
                "ties: the smaller cutoff; applied as detector.min_probability (keep p > max(cutoff, detector "
                "default)) to every row of the block",
        "grid": grid_kind,
        "per_row": {r: {"best": float(min(part.loc[part["mota"] == part["mota"].max(), "value"])),
                        "mota": {fmt_cutoff(v): float(m) for v, m in zip(part["value"], part["mota"], strict=True)}}
                    for r, part in grid.groupby("row", sort=False)},
        "rows": {cutoff_row_name(r): [*r.overrides, *cutoff_overrides(r, chosen, registry)] for r in rows},
        "rows_written": written,
    }
    buffer = grid.to_csv(index=False)
    atomic_write_text(out_dir / f"{block}.csv", buffer)
    atomic_write_text(out_dir / f"{block}.md", tune_markdown(block, grid, chosen, target, values, written))
    atomic_write_text(out_dir / f"{block}.yaml", yaml.safe_dump(summary, sort_keys=False, allow_unicode=True))
    return summary


def passed_on_of(cfg: Any) -> list[str]:
    """The :data:`PASSED_ON` settings of ``cfg`` that differ from ``conf/`` (unresolved, so the default lidar
    cache ``${results_dir}/cache/lidar`` stays the runs' own), as overrides for the tune runs."""
    from omegaconf import OmegaConf

    from framework.config import CONF_DIR, format_value

    defaults = yaml.safe_load((CONF_DIR / "config.yaml").read_text()) or {}
    defaults["dataset"] = yaml.safe_load((CONF_DIR / "dataset" / "kitti.yaml").read_text()) or {}
    plain = OmegaConf.to_container(cfg, resolve=False)
    out = []
    for key in PASSED_ON:
        group, _, leaf = key.rpartition(".")
        have, default = (plain.get(group, {}), defaults.get(group, {})) if group else (plain, defaults)
        if leaf in have and have[leaf] != default.get(leaf):
            out.append(f"{key}={format_value(OmegaConf.select(cfg, key))}")
    return out


def tune_from_config(cfg: Any) -> dict:
    """``python run.py mode=tune tune.block=<block> [tune.values=[...]] [tune.objective=...] [tune.n_jobs=N]``.

    Without a ``tune:`` section in ``conf/config.yaml`` the keys are given with ``+`` (``+tune.block=pointrcnn``).
    ``tune.write_rows=false`` writes the tables but no ``conf/row/<block>-cutoff_*.yaml``.
    """
    from omegaconf import OmegaConf

    block = OmegaConf.select(cfg, "tune.block", default=None)
    if not block:
        raise ConfigError("mode=tune needs tune.block=<block> (pointrcnn, voxeljones, monogrnet)")
    values = OmegaConf.select(cfg, "tune.values", default=None)
    values = DEFAULT_VALUES if values is None else OmegaConf.to_container(values) if not isinstance(
        values, (int, float)) else [values]
    try:
        values = [float(v) for v in values]
    except (TypeError, ValueError) as error:
        raise ConfigError(f"tune.values={values!r}: expected a list of numbers") from error
    summary = tune_block(str(block), Path(cfg.results_dir), values,
                         objective=str(OmegaConf.select(cfg, "tune.objective", default="wo_genuity")),
                         n_jobs=int(OmegaConf.select(cfg, "tune.n_jobs", default=1)),
                         write_rows=bool(OmegaConf.select(cfg, "tune.write_rows", default=True)),
                         passed_on=passed_on_of(cfg),
                         grid_kind=str(OmegaConf.select(cfg, "tune.grid", default="full")))
    out = Path(cfg.results_dir) / "tune" / f"{block}.md"
    print(out.read_text())
    print(f"cutoff of block {block}: {fmt_cutoff(summary['chosen'])} (chosen on scenes 10-20) -> {out} (.csv, .yaml); "
          f"rows: {', '.join(summary['rows_written']) or 'none written'}")
    return summary
