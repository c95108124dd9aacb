"""Re-score a finished run from its written files: ``python -m framework.evaluation RUN_DIR``.

Reads ``RUN_DIR/metrics.json`` (scenes, dataset root, evaluation policy), the ``estimates/`` and
``predictions/`` tables and the labels, and prints the metrics; nothing is re-run. With
``--check`` it exits 1 when any metric differs from the stored one (the run's files are the truth).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from framework.errors import PersistBenchError
from framework.evaluation.evaluate import load_run_scenes, score_scenes

KEYS = ("n_gt", "mota", "motp", "id_switches", "clear_id_switches", "hota", "idf1", "recall", "precision")


def rescore(run_dir: Path, threshold: float | None = None) -> dict:
    """The metrics of ``run_dir`` computed again from its tables (at its best threshold, or at ``threshold``)."""
    scenes, params = load_run_scenes(run_dir)
    return score_scenes(scenes, params, threshold=threshold)[0]


def main() -> None:
    parser = argparse.ArgumentParser(description="Re-score a PersistBench run from its written tables.")
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--check", action="store_true", help="exit 1 if a metric differs from metrics.json")
    args = parser.parse_args()
    try:
        metrics = rescore(args.run_dir)
        stored = json.loads((args.run_dir / "metrics.json").read_text())
    except (PersistBenchError, OSError, KeyError, TypeError, ValueError) as error:  # ValueError: bad JSON
        print(f"error: {args.run_dir}: {error}", file=sys.stderr)
        sys.exit(2)
    differ = [k for k in KEYS if metrics[k] != stored.get(k)]
    for key in KEYS:
        print(f"{key:18s} {metrics[key]}")
    if args.check and differ:
        print(f"differs from metrics.json: {', '.join(differ)}", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
