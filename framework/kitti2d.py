"""The standard KITTI 2-D tracking evaluation (TrackEval's ``Kitti2DBox``: HOTA, CLEAR) of a run's text files.

Why: the paper evaluation scores bird's-eye-view boxes (SPEC §2); a user who submits our files, or runs
TrackEval or the devkit on them, gets the KITTI 2-D numbers instead. This module runs exactly that
evaluation, so our outputs can be checked against the number other trackers publish (issue 18: AB3DMOT's
original outputs give HOTA 67.5 / MOTA 65.2 on the paper scenes). TrackEval is an optional test-time
dependency (``pip install --no-deps trackeval==1.3.0``); it is imported only here.

A run may cover part of a sequence (scene 1 is frames 181-447): the ground truth given to TrackEval is the
sequence's labels restricted to the run's frames, so frames the run never saw count neither way.

    python -m framework.kitti2d <run dir> [--files estimates|<submission>/data] [--root <kitti root>]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

from framework.errors import ConfigError, PersistBenchError
from framework.export import read_run
from framework.kitti.parsing import read_text


def _ground_truth(root: Path, scenes: list[list[int]], folder: Path) -> list[str]:
    """Write TrackEval's KITTI ground-truth folder (labels cut to the scenes' frames, a seqmap); the sequences."""
    frames: dict[int, list[tuple[int, int]]] = {}
    for sequence, first, end in scenes:
        frames.setdefault(int(sequence), []).append((int(first), int(end)))
    (folder / "label_02").mkdir(parents=True)
    seqmap = []
    for sequence, ranges in sorted(frames.items()):
        labels = read_text(root / "training" / "label_02" / f"{sequence:04d}.txt").splitlines()
        kept = [line for line in labels if line.strip()
                and any(a <= int(line.split()[0]) < b for a, b in ranges)]
        (folder / "label_02" / f"{sequence:04d}.txt").write_text("".join(f"{line}\n" for line in kept))
        seqmap.append(f"{sequence:04d} empty {0:06d} {max(b for _, b in ranges):06d}\n")
    (folder / "evaluate_tracking.seqmap.training").write_text("".join(seqmap))
    return [f"{sequence:04d}" for sequence in sorted(frames)]


def kitti_2d(files: Path, root: Path, scenes: list[list[int]]) -> dict[str, Any]:
    """HOTA, DetA, AssA, MOTA, MOTP, IDSW, ... (percent, counts) of the KITTI text files in ``files`` (Car).

    ``files`` holds ``NNNN.txt`` per sequence (a run's ``estimates/`` or an export's ``data/``); every row
    is scored, as the benchmark does. Also ``per_sequence``: HOTA and MOTA of each sequence.
    """
    try:
        import trackeval
    except ImportError:
        raise ConfigError("the KITTI 2-D evaluation needs TrackEval: pip install --no-deps trackeval==1.3.0 "
                          "tabulate") from None
    with tempfile.TemporaryDirectory(prefix="kitti2d-") as tmp:
        gt, trackers = Path(tmp) / "gt", Path(tmp) / "trackers"
        sequences = _ground_truth(Path(root), scenes, gt)
        (trackers / "run" / "data").mkdir(parents=True)
        for seq in sequences:
            (trackers / "run" / "data" / f"{seq}.txt").write_text(read_text(Path(files) / f"{seq}.txt"))
        quiet = {"PRINT_CONFIG": False, "PRINT_RESULTS": False, "TIME_PROGRESS": False, "OUTPUT_SUMMARY": False,
                 "OUTPUT_DETAILED": False, "PLOT_CURVES": False, "LOG_ON_ERROR": None, "USE_PARALLEL": False}
        dataset = trackeval.datasets.Kitti2DBox({"GT_FOLDER": str(gt), "TRACKERS_FOLDER": str(trackers),
                                                 "CLASSES_TO_EVAL": ["car"], "PRINT_CONFIG": False,
                                                 "OUTPUT_FOLDER": str(Path(tmp) / "out")})
        metrics = [trackeval.metrics.HOTA(), trackeval.metrics.CLEAR({"PRINT_CONFIG": False})]
        with contextlib.redirect_stdout(io.StringIO()):
            result, _ = trackeval.Evaluator(quiet).evaluate([dataset], metrics)
    per_seq = result["Kitti2DBox"]["run"]
    out = _summary(per_seq["COMBINED_SEQ"]["car"])
    out["per_sequence"] = {seq: {k: v for k, v in _summary(per_seq[seq]["car"]).items() if k in ("HOTA", "MOTA")}
                           for seq in sequences}
    return out


def _summary(res: dict[str, Any]) -> dict[str, float]:
    hota, clear = res["HOTA"], res["CLEAR"]
    out = {key: 100 * float(hota[key].mean()) for key in ("HOTA", "DetA", "AssA")}
    out.update({key: 100 * float(clear[key]) for key in ("MOTA", "MOTP")})
    out.update({key: int(clear[key]) for key in ("IDSW", "CLR_TP", "CLR_FN", "CLR_FP")})
    return out


def kitti_2d_of_run(run_dir: Path, files: Path | None = None, root: Path | None = None) -> dict[str, Any]:
    """:func:`kitti_2d` of a run's ``estimates/`` (or of ``files``) on the run's scenes and dataset root."""
    metrics = read_run(run_dir)
    root = Path(root) if root is not None else Path(metrics.get("config", {}).get("dataset_root", ""))
    return kitti_2d(Path(files) if files is not None else Path(run_dir) / "estimates", root, metrics["scenes"])


def main() -> None:
    parser = argparse.ArgumentParser(description="TrackEval's KITTI 2-D evaluation (HOTA, CLEAR) of a run's files.")
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--files", type=Path, default=None, help="folder of NNNN.txt (default: <run>/estimates)")
    parser.add_argument("--root", type=Path, default=None, help="KITTI root (default: the run's dataset root)")
    args = parser.parse_args()
    try:
        scores = kitti_2d_of_run(args.run_dir, args.files, args.root)
    except (PersistBenchError, OSError) as error:
        print(f"error: {error}", file=sys.stderr)
        sys.exit(2)
    print(json.dumps(scores, indent=1))


if __name__ == "__main__":
    main()
