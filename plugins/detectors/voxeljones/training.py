"""Train a VoxelJones cascade with xgboost and write it in the BT630 format (SPEC §4.2, §4.4).

Why xgboost instead of the authors' own booster: both are second-order (Newton) gradient boosting
of depth-3 trees on binary features; the authors' box search (exhaustive on a coarsened grid,
refined by face expansion) is replaced by a large random pool of candidate boxes from which
xgboost picks the best split at every node. What remains the authors' is the data (perturbed
positives, negatives away from every Car/Van, hard negatives mined with the current cascade),
the positive weight ``boost_bias`` = 2 and the per-tree rejection thresholds.

Pipeline of :func:`train_voxeljones`:

1. Simulated sweeps of KITTI tracking scenes 10–20 (never 0–9, which are evaluated), every
   ``frames_step``-th frame; one held-out sequence (19 by default) for validation.
2. Stage 1 (coarse, 10 trees): positives = every scored Car perturbed within the coarse cell
   (±0.275 m, ±1.1·π/16, ±0.055 m in height); negatives = random anchors in the view.
3. Mining: random anchors of every training frame are scored by the converted stage-1 cascade
   (with its thresholds); the survivors are the hard negatives, subsampled uniformly (the
   distribution the fine stage meets at inference, SPEC §4.4 step 1).
4. Stage 2 (fine, 20 trees, continuing the stage-1 booster via ``xgb_model=``): positives
   perturbed within the fine cell (±0.0625 m, ±π/32) that pass the coarse cascade, plus the hard
   negatives.
5. Conversion to (splits, leaves) and thresholds; the converted model is checked against
   xgboost's margin and leaf assignment on training samples before it is written.

Cascade thresholds (``leaves[:, 8]``), SPEC §4.4 step 7: after tree t, among the stage's
training positives still alive, the threshold is the ``c · N_total / N_alive`` quantile of their
cumulative scores, i.e. every tree culls about a fraction c of the stage's positives (trees 0–9
from the coarse positives, trees 10–29 from the fine positives that passed the coarse stage).
SPEC's c is 0.5 %; ours defaults to 0.2 % (:attr:`TrainingConfig.cull_fraction` says why).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

import numpy as np
import xgboost as xgb
from numba import njit, prange
from numpy.typing import NDArray

from framework.api import InputError
from framework.io import atomic_path, atomic_write_json
from framework.kitti.calib import read_calibration
from framework.kitti.labels import read_tracking_labels
from framework.kitti.layout import KittiTrackingRoot, default_root
from framework.lidar.cache import LidarCache
from framework.lidar.simulator import SimulatorParams, simulate_tracking_frame, tracking_drive
from plugins.detectors.voxeljones import training_data as td
from plugins.detectors.voxeljones.booster import (
    DEPTH,
    N_INTERNAL,
    REJECT_SCORE,
    booster_to_model,
    cascade_scores,
    cascade_thresholds,
    conversion_error,
    model_arrays,
    roc_auc,
    tree_contributions,
)

FloatArray = NDArray[np.float64]

#: Sequences that may be trained on: 10–20. Scenes 0–9 are the paper's evaluation scenes.
TRAIN_SEQUENCES: tuple[int, ...] = tuple(range(10, 21))
EVALUATED_SEQUENCES = frozenset(range(10))
#: Trees of each stage (BT630: 10 coarse + 20 fine).
N_COARSE_TREES, N_FINE_TREES = 10, 20
#: Default output (the lead's wiring expects it here).
DEFAULT_MODEL_PATH = Path(__file__).resolve().parents[3] / "data" / "voxeljones" / "persistbench_vj.npz"


@dataclass(frozen=True)
class TrainingConfig:
    """Every knob of a training run (all recorded in the statistics).

    Attributes
    ----------
    frames_step
        Use every this-many-th frame of each sequence (consecutive frames are 0.1 s apart and
        nearly identical; a stride keeps the run short without losing variety).
    seed
        Seeds the feature pool, every perturbation, negative draw and xgboost.
    sequences
        Training sequences (10–20 only).
    val_sequences
        Held out of training for the validation statistics (must be in ``sequences``' range 10–20).
    n_features
        Candidate boxes in the random pool.
    coarse_copies, fine_copies
        Perturbed copies of every car for stage 1 and stage 2.
    negatives_per_frame
        Random background anchors per frame for stage 1.
    grids_per_frame
        Mining grids per frame (each 576 window positions × 2 directions, see :func:`_mine`).
    max_hard_negatives
        Hard negatives kept (uniform subsample of the survivors; SPEC reservoir-samples 30 000).
    boost_bias
        Weight of a positive sample (SPEC ``boost_bias`` = 2).
    eta, reg_lambda, min_child_weight
        xgboost learning rate, L2 leaf regularisation and minimum hessian per child.
    cull_fraction
        Fraction of a stage's training positives each tree's threshold culls. SPEC's 0.5 % was set
        on 5720 real frames; on our nine simulated sequences the trees fit the training positives
        more tightly than held-out ones, and 0.5 % let only 50 % of the held-out sequence's cars
        through the coarse stage (0.08 % of background). 0.2 % keeps 73 % of them and 0.33 % of
        background, near the paper's "removes 99.8 % of negatives and 14 % of positives".
    z_shift
        Half-range [m] of the uniform height perturbation of positives (SPEC ±0.055 m; at most
        :data:`training_data.HEIGHT_MARGIN`).
    nthread
        xgboost and numba threads (0 = all cores).
    """

    frames_step: int = 4
    seed: int = 0
    sequences: tuple[int, ...] = TRAIN_SEQUENCES
    val_sequences: tuple[int, ...] = (19,)
    n_features: int = 4000
    coarse_copies: int = 2
    fine_copies: int = 2
    negatives_per_frame: int = 40
    grids_per_frame: int = 50
    max_hard_negatives: int = 30000
    boost_bias: float = 2.0
    eta: float = 0.4
    reg_lambda: float = 1.0
    min_child_weight: float = 1.0
    cull_fraction: float = 0.002
    z_shift: float = td.Z_SHIFT
    nthread: int = 0

    def validate(self) -> TrainingConfig:
        """Return self with tuples normalised; raise :class:`InputError` on an impossible setting."""
        seqs = tuple(int(s) for s in self.sequences)
        vals = tuple(int(s) for s in self.val_sequences)
        bad = sorted((set(seqs) | set(vals)) & EVALUATED_SEQUENCES)
        if bad:
            raise InputError(None, f"VoxelJones training: sequences {bad} are evaluated scenes (0–9); train and "
                                   f"validate on 10–20 only")
        if not set(seqs) - set(vals):
            raise InputError(None, "VoxelJones training: no training sequence left after the validation ones")
        positive_ints = {"frames_step": self.frames_step, "n_features": self.n_features,
                         "coarse_copies": self.coarse_copies, "fine_copies": self.fine_copies,
                         "negatives_per_frame": self.negatives_per_frame, "grids_per_frame": self.grids_per_frame,
                         "max_hard_negatives": self.max_hard_negatives}
        for name, value in positive_ints.items():
            if int(value) != value or value < 1:
                raise InputError(None, f"VoxelJones training: {name} must be a positive integer, got {value!r}")
        if not (self.boost_bias > 0 and self.eta > 0 and self.reg_lambda >= 0 and self.min_child_weight >= 0):
            raise InputError(None, "VoxelJones training: boost_bias and eta must be > 0, reg_lambda and "
                                   "min_child_weight >= 0")
        if not 0 <= self.cull_fraction < 0.1:
            raise InputError(None, f"VoxelJones training: cull_fraction must be in [0, 0.1), got {self.cull_fraction}")
        if not 0 <= self.z_shift <= td.HEIGHT_MARGIN:
            raise InputError(None, f"VoxelJones training: z_shift must be in [0, {td.HEIGHT_MARGIN}], "
                                   f"got {self.z_shift}")
        return replace(self, sequences=seqs, val_sequences=vals)


# ---------------------------------------------------------------------------------------------------
# Frames
# ---------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Frame:
    """One training frame: its points and labels."""

    sequence: int
    frame: int
    points: td.FramePoints
    labels: td.FrameLabels


def iter_frames(root: str | Path, sequences: tuple[int, ...], frames_step: int, cache_dir: str | Path | None,
                params: SimulatorParams) -> Iterator[Frame]:
    """Simulated frames 0, step, 2·step, … of every sequence (those with ego poses)."""
    tree = KittiTrackingRoot(root)
    cache = LidarCache(cache_dir, params) if cache_dir is not None else None
    for seq in sequences:
        labels = read_tracking_labels(tree.label_path(seq))
        calib = read_calibration(tree.calib_path(seq))
        n_poses = len(tracking_drive(str(Path(root).resolve()), int(seq), params).world_to_velo)
        for f in range(0, min(tree.num_frames(seq), n_poses), frames_step):
            sweep = (cache.sweep(root, seq, f) if cache is not None else
                     simulate_tracking_frame(root, seq, f, params))
            yield Frame(seq, f, td.prepare_frame(sweep, calib), td.frame_labels(labels[f]))


@dataclass
class _Samples:
    """Growing lists of voxel columns with their labels."""

    columns: list[NDArray[np.int32]]
    labels: list[NDArray[np.float64]]

    @classmethod
    def empty(cls) -> _Samples:
        return cls([], [])

    def add(self, columns: NDArray[np.int32], label: float) -> None:
        self.columns.append(columns)
        self.labels.append(np.full(len(columns), label))

    def arrays(self) -> tuple[NDArray[np.int32], FloatArray]:
        if not self.columns:
            return np.zeros((0, td.N_U, td.N_V), dtype=np.int32), np.zeros(0)
        return np.concatenate(self.columns), np.concatenate(self.labels)


def _nonempty(columns: NDArray[np.int32]) -> NDArray[np.int32]:
    """Anchor grids with at least one occupied voxel (an empty grid cannot be told from background)."""
    return columns[(columns != 0).any(axis=(1, 2))]


@dataclass
class _FrameSet:
    """The samples drawn from a set of frames (training or validation)."""

    frames: list[Frame]
    coarse_pos: NDArray[np.int32]
    fine_pos: NDArray[np.int32]
    random_neg: NDArray[np.int32]
    n_cars: int
    n_empty_cars: int


def _draw_samples(frames: list[Frame], config: TrainingConfig, salt: int) -> _FrameSet:
    coarse, fine, neg = [], [], []
    n_cars = n_empty = 0
    for fr in frames:
        rng = np.random.default_rng([config.seed, salt, fr.sequence, fr.frame])
        cars = fr.labels.cars
        n_cars += len(cars)
        if len(cars):
            exact = td.voxelise(fr.points, np.column_stack([cars, np.zeros(len(cars))]))
            visible = (exact != 0).any(axis=(1, 2))
            n_empty += int((~visible).sum())
            cars = cars[visible]
            coarse.append(_nonempty(td.voxelise(fr.points, td.perturbed_anchors(
                cars, config.coarse_copies, td.COARSE_SHIFT, td.COARSE_ANGLE, config.z_shift, rng))))
            fine.append(_nonempty(td.voxelise(fr.points, td.perturbed_anchors(
                cars, config.fine_copies, td.FINE_SHIFT, td.FINE_ANGLE, config.z_shift, rng))))
        neg.append(td.voxelise(fr.points, td.random_anchors(config.negatives_per_frame, fr.labels.avoid, rng)))
    empty = np.zeros((0, td.N_U, td.N_V), dtype=np.int32)
    cat = lambda xs: np.concatenate(xs) if xs else empty  # noqa: E731
    return _FrameSet(frames, cat(coarse), cat(fine), cat(neg), n_cars, n_empty)


#: Mining grid: 72 × 72 voxels (9 m) around a centre; anchor offsets x 0..23, y 8..31 cover 3 m × 3 m in
#: 0.125 m steps, the anchor centre at ((x − 12)/8, (y − 20)/8) m in the rotated frame (as inference).
MINE_GRID, MINE_CENTRE, MINE_OFFSETS, MINE_Y0 = 72, 36, 24, 8
#: Largest distance [m] from a grid centre at which a point can land in the grid (its corner).
MINE_REACH = 4.5 * math.sqrt(2.0) + 1e-6


def _mine(frames: list[Frame], coarse_model: Mapping[str, NDArray], config: TrainingConfig, grids_per_frame: int,
          limit: int, salt: int) -> tuple[NDArray[np.int32], int, int]:
    """Hard negatives: background windows that survive the coarse cascade, uniformly subsampled to ``limit``.

    Why windows on grids rather than random anchors: only ~0.1 % of background windows pass the
    coarse stage, so tens of millions must be scored. As at inference, one rotated 72 × 72 grid
    (random centre in the view, random angle in [0, π)) and its integral volume serve 576 anchor
    offsets × 2 directions (forward, backward), which makes a window cost a few box lookups. The
    windows are at the inference's own 0.125 m / grid-aligned positions, the distribution the fine
    stage meets. Windows whose centre is outside the view or within 1.75 m of a Car/Van are not
    negatives and are not counted. Survivors are re-voxelised at their poses with
    :func:`training_data.voxelise` (identical voxels, the anchor centre lies on a voxel boundary).

    Returns the kept columns, the number of valid windows scored and the number that survived.
    """
    splits, leaves = model_arrays(coarse_model)
    thresholds = np.ascontiguousarray(leaves[:, 8])
    off = (np.arange(MINE_OFFSETS) - 12) / td.VOXELS_PER_M
    du, dv = np.meshgrid(off, off, indexing="ij")  # rotated-frame anchor centres, (x, y − 8) offsets
    survivors: list[NDArray[np.int32]] = []
    scored = 0
    for fr in frames:
        rng = np.random.default_rng([config.seed, salt, fr.sequence, fr.frame])
        centres = td.random_anchors(grids_per_frame, np.zeros((0, 2)), rng)[:, :3]
        centres[:, 2] = rng.uniform(0.0, np.pi, len(centres))
        if len(centres) == 0:
            continue
        spec = fr.points.spec
        passed = np.zeros((len(centres), MINE_OFFSETS, MINE_OFFSETS, 2), dtype=np.bool_)
        _mine_kernel(fr.points.xs, fr.points.ys, fr.points.hs, fr.points.start, spec.nx, spec.ny, spec.x0, spec.y0,
                     spec.tile, np.ascontiguousarray(centres), np.ascontiguousarray(splits),
                     np.ascontiguousarray(leaves), thresholds, passed)
        c, s = np.cos(centres[:, 2])[:, None, None], np.sin(centres[:, 2])[:, None, None]
        wx = centres[:, 0, None, None] + c * du - s * dv
        wy = centres[:, 1, None, None] + s * du + c * dv
        valid = (wx > td.VIEW_X[0]) & (wx < td.VIEW_X[1]) & (np.abs(wy) < np.minimum(
            td.VIEW_Y, td.VIEW_SLOPE * wx - td.VIEW_OFFSET))
        avoid = fr.labels.avoid
        for ax, ay in avoid:
            valid &= (wx - ax) ** 2 + (wy - ay) ** 2 > td.AVOID_DISTANCE**2
        scored += 2 * int(valid.sum())
        hit = passed & valid[..., None]
        g, i, j, d = np.nonzero(hit)
        if len(g) == 0:
            continue
        heading = centres[g, 2] + np.pi * d
        poses = np.column_stack([wx[g, i, j], wy[g, i, j], heading, np.zeros(len(g))])
        survivors.append(td.voxelise(fr.points, poses))
    hard = np.concatenate(survivors) if survivors else np.zeros((0, td.N_U, td.N_V), dtype=np.int32)
    n_survived = len(hard)
    if n_survived > limit:
        keep = np.sort(np.random.default_rng([config.seed, salt]).choice(n_survived, limit, replace=False))
        hard = hard[keep]
    return hard, scored, n_survived


@njit(cache=True, parallel=True)
def _mine_kernel(xs: NDArray, ys: NDArray, hs: NDArray, start: NDArray, nx: int, ny: int, x0: float, y0: float,
                 tile: float, centres: NDArray, splits: NDArray, leaves: NDArray, thresholds: NDArray,
                 passed: NDArray) -> None:
    """``passed[g, x, y − 8, dir]`` = window (x, y, dir) of grid g survives every tree of ``splits``."""
    n_trees = splits.shape[0]
    reach2 = MINE_REACH * MINE_REACH
    for gi in prange(centres.shape[0]):
        cx, cy, th = centres[gi, 0], centres[gi, 1], centres[gi, 2]
        c, s = math.cos(th), math.sin(th)
        cols = np.zeros((MINE_GRID, MINE_GRID), dtype=np.int32)
        i_lo = max(int(math.floor((cx - MINE_REACH - x0) / tile)), 0)
        i_hi = min(int(math.floor((cx + MINE_REACH - x0) / tile)), nx - 1)
        j_lo = max(int(math.floor((cy - MINE_REACH - y0) / tile)), 0)
        j_hi = min(int(math.floor((cy + MINE_REACH - y0) / tile)), ny - 1)
        for i in range(i_lo, i_hi + 1):
            for j in range(j_lo, j_hi + 1):
                t = i * ny + j
                for p in range(start[t], start[t + 1]):
                    dx = xs[p] - cx
                    dy = ys[p] - cy
                    if dx * dx + dy * dy > reach2:
                        continue
                    gx = math.floor(td.VOXELS_PER_M * (c * dx + s * dy)) + MINE_CENTRE
                    gy = math.floor(td.VOXELS_PER_M * (c * dy - s * dx)) + MINE_CENTRE
                    if gx < 0 or gx >= MINE_GRID or gy < 0 or gy >= MINE_GRID:
                        continue
                    k = math.floor(td.VOXELS_PER_M * hs[p]) - 1
                    if k < 0 or k >= td.N_Z:
                        continue
                    cols[int(gx), int(gy)] |= np.int32(1) << np.int32(k)
        g = np.empty((MINE_GRID + 1, MINE_GRID + 1, td.N_Z + 1), dtype=np.int32)
        g[0, :, :] = 0
        g[:, 0, :] = 0
        g[:, :, 0] = 0
        for i in range(MINE_GRID):
            for j in range(MINE_GRID):
                col = cols[i, j]
                run = 0
                for k in range(td.N_Z):
                    run += (col >> k) & 1
                    g[i + 1, j + 1, k + 1] = run + g[i, j + 1, k + 1] + g[i + 1, j, k + 1] - g[i, j, k + 1]
        for x in range(MINE_OFFSETS):
            for yy in range(MINE_OFFSETS):
                y = yy + MINE_Y0
                for d in range(2):
                    score = 0.0
                    alive = True
                    for t in range(n_trees):
                        node = 0
                        for _ in range(DEPTH):
                            b = splits[t, node]
                            if d == 0:
                                u0, u1, v0, v1 = x + b[0], x + b[3], y + b[1], y + b[4]
                            else:
                                u0, u1, v0, v1 = x + td.N_U - b[3], x + td.N_U - b[0], y + td.N_V - b[4], \
                                    y + td.N_V - b[1]
                            present = td.box_count(g, u0, v0, b[2], u1, v1, b[5]) > 0
                            node = 2 * node + 1 if present else 2 * node + 2
                        score += leaves[t, node - N_INTERNAL]
                        if score < thresholds[t]:
                            alive = False
                            break
                    passed[gi, x, yy, d] = alive


def _params(config: TrainingConfig, intercept: float) -> dict:
    return {"objective": "binary:logistic", "max_depth": DEPTH, "eta": config.eta, "lambda": config.reg_lambda,
            "min_child_weight": config.min_child_weight, "tree_method": "hist", "max_bin": 4,
            "base_score": 1.0 / (1.0 + math.exp(-intercept)), "seed": config.seed,
            "nthread": config.nthread or (os.cpu_count() or 1), "verbosity": 0}


def _weighted_intercept(labels: FloatArray, boost_bias: float) -> float:
    """The constant margin minimising the weighted logistic loss: logit of the weighted positive share."""
    wp = boost_bias * float(labels.sum())
    wn = float(len(labels) - labels.sum())
    if wp <= 0 or wn <= 0:
        raise InputError(None, f"VoxelJones training needs positives and negatives; got {int(labels.sum())} "
                               f"positives and {int(wn)} negatives (more frames, or a smaller frames_step)")
    return math.log(wp / wn)


def _dmatrix(features: NDArray[np.uint8], labels: FloatArray, boost_bias: float) -> xgb.QuantileDMatrix:
    weight = np.where(labels > 0, boost_bias, 1.0)
    return xgb.QuantileDMatrix(features, label=labels, weight=weight, max_bin=4)


# ---------------------------------------------------------------------------------------------------
# Entry point
# ---------------------------------------------------------------------------------------------------

def train_voxeljones(root: str | Path | None = None, out_path: str | Path | None = DEFAULT_MODEL_PATH,
                     frames_step: int = 4, seed: int = 0, *, cache_dir: str | Path | None = None,
                     params: SimulatorParams | None = None, log: Callable[[str], None] | None = None,
                     **options: object) -> dict:
    """Train a 30-tree VoxelJones cascade on simulated KITTI tracking scenes 10–20 and save it.

    Why one long function (about 120 lines): it is the pipeline of the module docstring, steps 1–5 in
    order, each a few calls to the helpers above; splitting it would only pass its dozen intermediate
    results between functions. The conversion and scoring live in :mod:`.booster`.

    Parameters
    ----------
    root
        KITTI tracking tree (labels, calib, poses); the embedded one by default.
    out_path
        Where to write the npz (``splits`` (30, 8, 6) int64, ``leaves`` (30, 9) float64, BT630's
        layout) and, beside it, ``<stem>.json`` with these statistics; ``None`` writes nothing.
    frames_step, seed
        See :class:`TrainingConfig`.
    cache_dir
        Lidar cache directory (``dataset.lidar_cache``) to reuse simulated sweeps; ``None``
        simulates every sweep afresh (about 40 ms each).
    params
        Simulator settings (the defaults, as every run uses).
    log
        Called with one progress line per step (e.g. ``print``).
    **options
        Any other :class:`TrainingConfig` field.

    Returns
    -------
    dict
        Statistics: sample counts, pass rates of the cascade, train/validation AUCs, the
        conversion check and timings (seconds).

    Raises
    ------
    InputError
        An unknown option, an evaluated scene (0–9) among the sequences, a bad setting, or no
        positives/negatives to train on.
    """
    names = {f.name for f in fields(TrainingConfig)}
    unknown = sorted(set(options) - names)
    if unknown:
        raise InputError(None, f"VoxelJones training: unknown option(s) {unknown}; known: {sorted(names)}")
    config = TrainingConfig(frames_step=frames_step, seed=seed, **options).validate()  # type: ignore[arg-type]
    root = Path(root) if root is not None else default_root()
    params = params or SimulatorParams()
    say = log or (lambda _msg: None)
    timing: dict[str, float] = {}
    t0 = time.perf_counter()

    train_seqs = tuple(s for s in config.sequences if s not in config.val_sequences)
    frames = list(iter_frames(root, train_seqs, config.frames_step, cache_dir, params))
    val_frames = list(iter_frames(root, config.val_sequences, config.frames_step, cache_dir, params))
    timing["frames"] = time.perf_counter() - t0
    say(f"frames: {len(frames)} training, {len(val_frames)} validation ({timing['frames']:.1f} s)")

    rng = np.random.default_rng([config.seed, 1])
    boxes = td.random_boxes(config.n_features, rng)
    train = _draw_samples(frames, config, salt=2)
    val = _draw_samples(val_frames, config, salt=3)

    # Stage 1: coarse positives against random negatives.
    t = time.perf_counter()
    cols1 = np.concatenate([train.coarse_pos, train.random_neg])
    y1 = np.concatenate([np.ones(len(train.coarse_pos)), np.zeros(len(train.random_neg))])
    x1 = td.box_features(cols1, boxes)
    intercept = _weighted_intercept(y1, config.boost_bias)
    booster = xgb.train(_params(config, intercept), _dmatrix(x1, y1, config.boost_bias), N_COARSE_TREES)
    coarse = booster_to_model(booster, boxes)
    pos_cum = np.cumsum(tree_contributions(train.coarse_pos, coarse), axis=1)
    coarse["leaves"][:, 8] = cascade_thresholds(pos_cum, config.cull_fraction)
    timing["stage1"] = time.perf_counter() - t
    say(f"stage 1: {len(train.coarse_pos)} positives, {len(train.random_neg)} negatives "
        f"({timing['stage1']:.1f} s)")

    # Mining with the coarse cascade.
    t = time.perf_counter()
    hard, n_scored, n_survived = _mine(frames, coarse, config, config.grids_per_frame, config.max_hard_negatives, 4)
    coarse_pass = lambda cols: (cascade_scores(tree_contributions(cols, coarse), coarse["leaves"][:, 8])  # noqa: E731
                                > REJECT_SCORE + N_COARSE_TREES)
    fine_pos = train.fine_pos[coarse_pass(train.fine_pos)] if len(train.fine_pos) else train.fine_pos
    timing["mining"] = time.perf_counter() - t
    say(f"mining: {n_survived} of {n_scored} background windows pass the coarse cascade; {len(hard)} kept "
        f"({timing['mining']:.1f} s)")

    # Stage 2: fine positives that pass the coarse stage against the hard negatives.
    t = time.perf_counter()
    cols2 = np.concatenate([fine_pos, hard])
    y2 = np.concatenate([np.ones(len(fine_pos)), np.zeros(len(hard))])
    if len(fine_pos) == 0 or len(hard) == 0:
        raise InputError(None, f"VoxelJones training: stage 2 needs positives and hard negatives; got "
                               f"{len(fine_pos)} and {len(hard)} (more frames or grids_per_frame)")
    x2 = td.box_features(cols2, boxes)
    booster = xgb.train(_params(config, intercept), _dmatrix(x2, y2, config.boost_bias), N_FINE_TREES,
                        xgb_model=booster)
    model = booster_to_model(booster, boxes)
    model["leaves"][:N_COARSE_TREES, 8] = coarse["leaves"][:, 8]
    fine_cum = np.cumsum(tree_contributions(fine_pos, model), axis=1)[:, N_COARSE_TREES:]
    model["leaves"][N_COARSE_TREES:, 8] = cascade_thresholds(fine_cum, config.cull_fraction)
    timing["stage2"] = time.perf_counter() - t
    say(f"stage 2: {len(fine_pos)} positives, {len(hard)} hard negatives ({timing['stage2']:.1f} s)")

    # Checks and statistics.
    t = time.perf_counter()
    check_rows = np.random.default_rng([config.seed, 5]).choice(len(cols2), min(len(cols2), 2000), replace=False)
    conversion = conversion_error(booster, model, cols2[check_rows], x2[check_rows])
    if conversion["leaf_mismatch_fraction"] > 0 or conversion["max_abs_margin_diff"] > 1e-4:
        raise AssertionError(f"converted VoxelJones model differs from xgboost: {conversion}")
    val_hard, val_scored, val_survived = _mine(val_frames, coarse, config, max(config.grids_per_frame // 3, 1),
                                               config.max_hard_negatives, 6)
    stats = _statistics(model, train, val, fine_pos, hard, val_hard, config)
    stats.update(n_train_frames=len(frames), n_val_frames=len(val_frames), n_features=len(boxes),
                 mined_anchors=n_scored, mined_survivors=n_survived, val_mined_anchors=val_scored,
                 val_mined_survivors=val_survived, conversion=conversion, intercept=intercept,
                 config={k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(config).items()})
    timing["statistics"] = time.perf_counter() - t
    timing["total"] = time.perf_counter() - t0
    stats["seconds"] = {k: round(v, 2) for k, v in timing.items()}
    say(f"done in {timing['total']:.1f} s: val AUC {stats['auc_val']:.4f}, hard {stats['auc_val_hard']:.4f}")
    if out_path is not None:
        save_model(out_path, model, stats)
        stats["path"] = str(out_path)
    return stats


def _statistics(model: dict[str, NDArray], train: _FrameSet, val: _FrameSet, fine_pos: NDArray[np.int32],
                hard: NDArray[np.int32], val_hard: NDArray[np.int32], config: TrainingConfig) -> dict:
    """Counts, AUCs (full 30-tree margin, no thresholds) and cascade pass rates."""
    leaves = model["leaves"]
    thresholds = leaves[:, 8]

    def margins(cols: NDArray[np.int32]) -> FloatArray:
        return tree_contributions(cols, model) if len(cols) else np.zeros((0, len(leaves)))

    def passes(contrib: FloatArray, n_trees: int) -> float:
        if len(contrib) == 0:
            return float("nan")
        return float((cascade_scores(contrib[:, :n_trees], thresholds[:n_trees]) > REJECT_SCORE + n_trees).mean())

    out: dict[str, object] = {}
    for name, fs, hard_set in (("train", train, hard), ("val", val, val_hard)):
        cp, fp, rn, hn = (margins(c) for c in (fs.coarse_pos, fs.fine_pos, fs.random_neg, hard_set))
        fp_coarse = fp[:, :N_COARSE_TREES]
        fp_passing = fp[cascade_scores(fp_coarse, thresholds[:N_COARSE_TREES]) > REJECT_SCORE + N_COARSE_TREES] \
            if len(fp) else fp
        out[f"cars_{name}"] = fs.n_cars
        out[f"cars_without_points_{name}"] = fs.n_empty_cars
        out[f"positives_coarse_{name}"] = len(fs.coarse_pos)
        out[f"positives_fine_{name}"] = len(fs.fine_pos)
        out[f"negatives_random_{name}"] = len(fs.random_neg)
        out[f"negatives_hard_{name}"] = len(hard_set)
        out[f"auc_stage1_{name}"] = roc_auc(cp[:, :N_COARSE_TREES].sum(1), rn[:, :N_COARSE_TREES].sum(1))
        out[f"auc_{name}"] = roc_auc(fp.sum(1), rn.sum(1))
        out[f"auc_{name}_hard"] = roc_auc(fp_passing.sum(1), hn.sum(1))
        out[f"coarse_pass_positives_{name}"] = passes(cp, N_COARSE_TREES)
        out[f"coarse_pass_random_negatives_{name}"] = passes(rn, N_COARSE_TREES)
        out[f"cascade_pass_fine_positives_{name}"] = passes(fp, len(leaves))
        out[f"cascade_pass_hard_negatives_{name}"] = passes(hn, len(leaves))
    out["positives"] = len(train.coarse_pos) + len(fine_pos)
    out["negatives"] = len(train.random_neg) + len(hard)
    out["thresholds"] = [round(float(v), 4) for v in thresholds]
    return out


def save_model(path: str | Path, model: Mapping[str, NDArray], stats: dict | None = None) -> None:
    """Write ``splits`` and ``leaves`` (BT630 layout) atomically, and the statistics as ``<stem>.json``."""
    path = Path(path)
    splits, leaves = model_arrays(model)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, splits=splits.astype(np.int64), leaves=leaves.astype(np.float64))
    if stats is not None:
        atomic_write_json(path.with_suffix(".json"), stats)
