"""The frames and the samples of a VoxelJones training run (SPEC §4.2): positives and random negatives.

Why a module of its own: what goes into the booster (which frames, how every car is perturbed into
positives, where the random negatives come from) is one question, apart from how it is boosted
(:mod:`.training`) and how hard negatives are mined (:mod:`.mining`).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from framework.kitti.calib import read_calibration
from framework.kitti.labels import read_tracking_labels
from framework.kitti.layout import KittiTrackingRoot
from framework.lidar.cache import LidarCache
from framework.lidar.simulator import SimulatorParams, simulate_tracking_frame, tracking_drive
from plugins.detectors.voxeljones import training_data as td
from plugins.detectors.voxeljones.training_config import TrainingConfig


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


def _nonempty(columns: NDArray[np.int32]) -> NDArray[np.int32]:
    """Anchor grids with at least one occupied voxel (an empty grid cannot be told from background)."""
    return columns[(columns != 0).any(axis=(1, 2))]


@dataclass
class FrameSet:
    """The samples drawn from a set of frames (training or validation)."""

    frames: list[Frame]
    coarse_pos: NDArray[np.int32]
    fine_pos: NDArray[np.int32]
    random_neg: NDArray[np.int32]
    n_cars: int
    n_empty_cars: int


def draw_samples(frames: list[Frame], config: TrainingConfig, salt: int) -> FrameSet:
    """Positives (coarse and fine perturbations of every car with points) and random negatives of ``frames``.

    Every frame draws from its own generator (seed, ``salt``, sequence, frame), so a frame's samples do not
    depend on which other frames are in the set.
    """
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
    return FrameSet(frames, cat(coarse), cat(fine), cat(neg), n_cars, n_empty)
