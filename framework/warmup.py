"""Compile the evaluation's numba kernels in a second process while the run detects and tracks.

Why: on a fresh clone numba compiles every kernel a run uses (``cache=True`` keeps them for later
runs). The evaluation's — the sequence matcher, the BEV IoU — are a third of that compilation on the
README's first run, and the run needs them only after its last frame. With a spare core, a child
process compiles them in the meantime into the same on-disk cache, and the run loads them from there.

The child scores a small real scene — the embedded labels of scene 0, frames 0–19, as estimates and
as 10-frame predictions, written and read back as KITTI text — through :func:`evaluate_scenes`, the
run's own path, so it compiles the run's specialisations (argument types, read-only flags).

It starts only when it can help: at least two CPUs are available to this process, the run is not
one job of a multirun (its siblings use the other cores), and the warm-up has not yet succeeded for
this code — a mark ``evaluation-<digest>.warm`` beside numba's cache (``NUMBA_CACHE_DIR``, else
``framework/evaluation/__pycache__``), the digest over the evaluation and geometry sources and the
numpy/numba versions. Removing numba's cache without the mark costs only the parallelism. Runs
started together start one child between them (a ``.pending`` claim beside the mark). The run waits
for the child before evaluating (compiling a kernel twice at once only slows both); a failed child
is ignored — the run then compiles what it needs itself, as without a warm-up.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: Longest the run waits for the child before evaluating [s]; it then compiles what is missing itself.
WAIT_SECONDS = 120.0

_FRAMEWORK = Path(__file__).resolve().parent
_SOURCES = ("evaluation", "geometry", "estimates.py", "ground_truth.py", "assignment.py")


def code_digest() -> str:
    """sha256 over the sources whose kernels the warm-up compiles, and the numpy and numba versions."""
    import numba
    import numpy

    h = hashlib.sha256(f"numpy {numpy.__version__}; numba {numba.__version__}; {sys.version}\n".encode())
    for name in _SOURCES:
        path = _FRAMEWORK / name
        for file in sorted(path.rglob("*.py")) if path.is_dir() else [path]:
            h.update(file.relative_to(_FRAMEWORK).as_posix().encode() + b"\0" + file.read_bytes() + b"\0")
    return h.hexdigest()


def mark_path() -> Path:
    """Where a successful warm-up leaves its mark (beside the evaluation's numba cache)."""
    folder = Path(os.environ["NUMBA_CACHE_DIR"]) if os.environ.get("NUMBA_CACHE_DIR") else (
        _FRAMEWORK / "evaluation" / "__pycache__")
    return folder / f"evaluation-{code_digest()[:16]}.warm"


def _claim(pending: Path) -> bool:
    """Create ``pending`` unless another process's warm-up holds it (runs started together start one child).

    A claim older than twice :data:`WAIT_SECONDS` is a crashed child's: it is taken over. False also when
    the folder is not writable (the child could not leave its mark either).
    """
    try:
        pending.parent.mkdir(parents=True, exist_ok=True)
        try:
            os.close(os.open(pending, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
            return True
        except FileExistsError:
            if time.time() - pending.stat().st_mtime < 2 * WAIT_SECONDS:
                return False
            pending.touch()
            return True
    except OSError:
        return False


def _cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def _in_multirun() -> bool:
    try:
        from hydra.core.hydra_config import HydraConfig
        from hydra.types import RunMode
    except ImportError:
        return False
    return HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN


class EvaluationWarmup:
    """The child process, if one was started (:meth:`start`); :meth:`wait` before evaluating."""

    def __init__(self, process: subprocess.Popen | None) -> None:
        self.process = process

    _started: EvaluationWarmup | None = None  #: the process's warm-up: one child per process at most

    @classmethod
    def start(cls) -> EvaluationWarmup:
        """Start the child when it can help (see the module docstring), else a no-op warm-up.

        ``PERSISTBENCH_WARMUP=0`` turns it off (the child itself runs with it).
        """
        if cls._started is not None:
            return cls._started
        cls._started = cls(None)
        if os.environ.get("PERSISTBENCH_WARMUP", "1") == "0" or _cpus() < 2 or _in_multirun():
            return cls._started
        mark = mark_path()
        if mark.exists() or not _claim(mark.with_suffix(".pending")):
            return cls._started
        env = {**os.environ, "NUMBA_NUM_THREADS": "1", "PERSISTBENCH_WARMUP": "0"}
        process = subprocess.Popen([sys.executable, "-m", "framework.warmup"], cwd=_FRAMEWORK.parent, env=env,
                                   stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        cls._started = cls(process)
        return cls._started

    def wait(self) -> bool:
        """Wait for the child (at most :data:`WAIT_SECONDS`); True when it finished and succeeded."""
        if self.process is None:
            return False
        try:
            return self.process.wait(timeout=WAIT_SECONDS) == 0
        except subprocess.TimeoutExpired:
            return False


def warm() -> None:
    """Score the labels of scene 0, frames 0–19, as the run scores its tables; then leave the mark."""
    import numpy as np

    from framework.estimates import EstimateTable
    from framework.evaluation.evaluate import SceneData, evaluate_scenes
    from framework.evaluation.prepare import EvalParams
    from framework.ground_truth import CAR, VAN
    from framework.io import atomic_write_text
    from framework.kitti.calib import read_calibration
    from framework.kitti.labels import read_tracking_labels
    from framework.kitti.layout import KittiTrackingRoot, default_root
    from framework.types import TrackEstimates

    first, end, horizon = 0, 20, 10
    root = KittiTrackingRoot(default_root())
    labels = read_tracking_labels(root.label_path(0))  # the whole file, as a run's scene holds it
    calibration = read_calibration(root.calib_path(0))
    estimates = []
    for frame in range(first, end):
        truth = labels[frame]
        rows = np.flatnonzero(np.isin(truth.category, (CAR, VAN)))
        boxes = truth.boxes.take(rows)
        estimates.append(TrackEstimates(frame, truth.track_id[rows], boxes, np.linspace(0.9, 0.5, len(rows)),
                                        {horizon: boxes}))
    with tempfile.TemporaryDirectory() as tmp:
        tables = []
        for name, table in (("estimates", EstimateTable.from_estimates(estimates)),
                            ("predictions", EstimateTable.from_estimates(estimates, horizon=horizon))):
            path = Path(tmp) / f"{name}.txt"
            table.to_kitti_text(path, calibration)
            tables.append(EstimateTable.read_kitti_text(path))
    evaluate_scenes([SceneData(0, first, end, labels, calibration, *tables)], EvalParams())
    mark = mark_path()
    mark.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(mark, "the evaluation's numba kernels were compiled for this code (framework/warmup.py)\n")


if __name__ == "__main__":
    try:
        warm()
    finally:
        mark_path().with_suffix(".pending").unlink(missing_ok=True)
