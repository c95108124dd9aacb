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
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import xgboost as xgb
from numpy.typing import NDArray

from framework.errors import ConfigError
from framework.io import atomic_path, atomic_write_json
from framework.kitti.layout import default_root
from framework.lidar.simulator import SimulatorParams
from plugins.detectors.voxeljones import training_data as td
from plugins.detectors.voxeljones.booster import (
    DEPTH,
    REJECT_SCORE,
    booster_to_model,
    cascade_scores,
    cascade_thresholds,
    conversion_error,
    model_arrays,
    roc_auc,
    tree_contributions,
)
from plugins.detectors.voxeljones.mining import mine_hard_negatives
from plugins.detectors.voxeljones.training_config import (
    DEFAULT_MODEL_PATH,
    N_COARSE_TREES,
    N_FINE_TREES,
    TrainingConfig,
    training_config,
)
from plugins.detectors.voxeljones.training_samples import Frame, FrameSet, draw_samples, iter_frames

FloatArray = NDArray[np.float64]
Model = dict[str, NDArray]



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
        raise ConfigError(f"VoxelJones training needs positives and negatives; got {int(labels.sum())} "
                          f"positives and {int(wn)} negatives (more frames, or a smaller frames_step)")
    return math.log(wp / wn)


def _dmatrix(features: NDArray[np.uint8], labels: FloatArray, boost_bias: float) -> xgb.QuantileDMatrix:
    weight = np.where(labels > 0, boost_bias, 1.0)
    return xgb.QuantileDMatrix(features, label=labels, weight=weight, max_bin=4)


def train_voxeljones(root: str | Path | None = None, out_path: str | Path | None = DEFAULT_MODEL_PATH,
                     frames_step: int = 4, seed: int = 0, *, cache_dir: str | Path | None = None,
                     params: SimulatorParams | None = None, log: Callable[[str], None] | None = None,
                     **options: object) -> dict:
    """Train a 30-tree VoxelJones cascade on simulated KITTI tracking scenes 10–20 and save it.

    The pipeline of the module docstring, steps 1–5 in order: each stage is a function below, the
    conversion and scoring live in :mod:`.booster`, the mining in :mod:`.mining`.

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
    ConfigError
        An unknown option, an evaluated scene (0–9) among the sequences, a bad setting, or no
        positives/negatives to train on.
    """
    config = training_config(frames_step, seed, options)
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
    train = draw_samples(frames, config, salt=2)
    val = draw_samples(val_frames, config, salt=3)

    boosted = _boost(frames, train, boxes, config, say, timing)

    t = time.perf_counter()
    conversion = _checked_conversion(boosted.booster, boosted.model, boosted.cols2, boosted.x2, config.seed)
    val_hard, val_scored, val_survived = mine_hard_negatives(val_frames, boosted.coarse, config,
                                                             max(config.grids_per_frame // 3, 1),
                                                             config.max_hard_negatives, 6)
    stats = _statistics(boosted.model, train, val, boosted.fine_pos, boosted.hard, val_hard, config)
    stats.update(n_train_frames=len(frames), n_val_frames=len(val_frames), n_features=len(boxes),
                 mined_anchors=boosted.n_scored, mined_survivors=boosted.n_survived, val_mined_anchors=val_scored,
                 val_mined_survivors=val_survived, conversion=conversion, intercept=boosted.intercept,
                 config={k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(config).items()})
    timing["statistics"] = time.perf_counter() - t
    timing["total"] = time.perf_counter() - t0
    stats["seconds"] = {k: round(v, 2) for k, v in timing.items()}
    say(f"done in {timing['total']:.1f} s: val AUC {stats['auc_val']:.4f}, hard {stats['auc_val_hard']:.4f}")
    if out_path is not None:
        save_model(out_path, boosted.model, stats)
        stats["path"] = str(out_path)
    return stats


@dataclass(frozen=True)
class _Boosted:
    """What the two boosting stages leave: the booster, the coarse and full models, the samples used later."""

    booster: xgb.Booster
    coarse: Model
    model: Model
    intercept: float
    fine_pos: NDArray[np.int32]
    hard: NDArray[np.int32]
    n_scored: int
    n_survived: int
    cols2: NDArray[np.int32]
    x2: NDArray[np.uint8]


def _boost(frames: list[Frame], train: FrameSet, boxes: NDArray, config: TrainingConfig,
           say: Callable[[str], None], timing: dict[str, float]) -> _Boosted:
    """Steps 2–4 of the module docstring: stage 1, mining with its cascade, stage 2; times each in ``timing``."""
    t = time.perf_counter()
    booster, coarse, intercept = _coarse_stage(train, boxes, config)
    timing["stage1"] = time.perf_counter() - t
    say(f"stage 1: {len(train.coarse_pos)} positives, {len(train.random_neg)} negatives "
        f"({timing['stage1']:.1f} s)")

    t = time.perf_counter()
    hard, n_scored, n_survived = mine_hard_negatives(frames, coarse, config, config.grids_per_frame,
                                                     config.max_hard_negatives, 4)
    fine_pos = _passing_coarse(train.fine_pos, coarse)
    timing["mining"] = time.perf_counter() - t
    say(f"mining: {n_survived} of {n_scored} background windows pass the coarse cascade; {len(hard)} kept "
        f"({timing['mining']:.1f} s)")

    t = time.perf_counter()
    booster, model, cols2, x2 = _fine_stage(booster, coarse, fine_pos, hard, boxes, intercept, config)
    timing["stage2"] = time.perf_counter() - t
    say(f"stage 2: {len(fine_pos)} positives, {len(hard)} hard negatives ({timing['stage2']:.1f} s)")
    return _Boosted(booster, coarse, model, intercept, fine_pos, hard, n_scored, n_survived, cols2, x2)


def _coarse_stage(train: FrameSet, boxes: NDArray, config: TrainingConfig) -> tuple[xgb.Booster, Model, float]:
    """Stage 1: the coarse positives against the random negatives; the booster, its model and the intercept.

    The model's thresholds are the coarse positives' cull quantiles (module docstring).
    """
    cols1 = np.concatenate([train.coarse_pos, train.random_neg])
    y1 = np.concatenate([np.ones(len(train.coarse_pos)), np.zeros(len(train.random_neg))])
    x1 = td.box_features(cols1, boxes)
    intercept = _weighted_intercept(y1, config.boost_bias)
    booster = xgb.train(_params(config, intercept), _dmatrix(x1, y1, config.boost_bias), N_COARSE_TREES)
    coarse = booster_to_model(booster, boxes)
    pos_cum = np.cumsum(tree_contributions(train.coarse_pos, coarse), axis=1)
    coarse["leaves"][:, 8] = cascade_thresholds(pos_cum, config.cull_fraction)
    return booster, coarse, intercept


def _passing_coarse(columns: NDArray[np.int32], coarse: Model) -> NDArray[np.int32]:
    """The voxel columns that pass every tree of the coarse cascade (with its thresholds)."""
    if not len(columns):
        return columns
    scores = cascade_scores(tree_contributions(columns, coarse), coarse["leaves"][:, 8])
    return columns[scores > REJECT_SCORE + N_COARSE_TREES]


def _fine_stage(booster: xgb.Booster, coarse: Model, fine_pos: NDArray[np.int32], hard: NDArray[np.int32],
                boxes: NDArray, intercept: float, config: TrainingConfig
                ) -> tuple[xgb.Booster, Model, NDArray[np.int32], NDArray[np.uint8]]:
    """Stage 2: the stage-1 booster continued on the fine positives against the hard negatives.

    Returns the booster, the 30-tree model (coarse thresholds kept, fine ones from the fine positives),
    and the stage's samples (columns and box features) for the conversion check.
    """
    cols2 = np.concatenate([fine_pos, hard])
    y2 = np.concatenate([np.ones(len(fine_pos)), np.zeros(len(hard))])
    if len(fine_pos) == 0 or len(hard) == 0:
        raise ConfigError(f"VoxelJones training: stage 2 needs positives and hard negatives; got "
                          f"{len(fine_pos)} and {len(hard)} (more frames or grids_per_frame)")
    x2 = td.box_features(cols2, boxes)
    booster = xgb.train(_params(config, intercept), _dmatrix(x2, y2, config.boost_bias), N_FINE_TREES,
                        xgb_model=booster)
    model = booster_to_model(booster, boxes)
    model["leaves"][:N_COARSE_TREES, 8] = coarse["leaves"][:, 8]
    fine_cum = np.cumsum(tree_contributions(fine_pos, model), axis=1)[:, N_COARSE_TREES:]
    model["leaves"][N_COARSE_TREES:, 8] = cascade_thresholds(fine_cum, config.cull_fraction)
    return booster, model, cols2, x2


def _checked_conversion(booster: xgb.Booster, model: Model, columns: NDArray[np.int32],
                        features: NDArray[np.uint8], seed: int) -> dict:
    """The conversion check on up to 2000 stage-2 samples; raises if the converted model differs from xgboost."""
    check_rows = np.random.default_rng([seed, 5]).choice(len(columns), min(len(columns), 2000), replace=False)
    conversion = conversion_error(booster, model, columns[check_rows], features[check_rows])
    if conversion["leaf_mismatch_fraction"] > 0 or conversion["max_abs_margin_diff"] > 1e-4:
        raise AssertionError(f"converted VoxelJones model differs from xgboost: {conversion}")
    return conversion


def _statistics(model: dict[str, NDArray], train: FrameSet, val: FrameSet, fine_pos: NDArray[np.int32],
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
