"""The knobs of a VoxelJones training run and their validation (SPEC §4.2, §4.4).

Why a module of its own: the settings, their defaults and the reasons for the defaults that differ
from SPEC (``cull_fraction``) are what a reader of a trained model's statistics looks up; they are
apart from the pipeline (:mod:`.training`) that uses them.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from pathlib import Path

from framework.errors import ConfigError
from plugins.detectors.voxeljones import training_data as td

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
        Mining grids per frame (each 576 window positions × 2 directions, see :func:`.mining.mine_hard_negatives`).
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
        """Return self with tuples normalised; raise :class:`ConfigError` on an impossible setting."""
        seqs = tuple(int(s) for s in self.sequences)
        vals = tuple(int(s) for s in self.val_sequences)
        bad = sorted((set(seqs) | set(vals)) & EVALUATED_SEQUENCES)
        if bad:
            raise ConfigError(f"VoxelJones training: sequences {bad} are evaluated scenes (0–9); train and "
                              f"validate on 10–20 only")
        if not set(seqs) - set(vals):
            raise ConfigError("VoxelJones training: no training sequence left after the validation ones")
        positive_ints = {"frames_step": self.frames_step, "n_features": self.n_features,
                         "coarse_copies": self.coarse_copies, "fine_copies": self.fine_copies,
                         "negatives_per_frame": self.negatives_per_frame, "grids_per_frame": self.grids_per_frame,
                         "max_hard_negatives": self.max_hard_negatives}
        for name, value in positive_ints.items():
            if int(value) != value or value < 1:
                raise ConfigError(f"VoxelJones training: {name} must be a positive integer, got {value!r}")
        if not (self.boost_bias > 0 and self.eta > 0 and self.reg_lambda >= 0 and self.min_child_weight >= 0):
            raise ConfigError("VoxelJones training: boost_bias and eta must be > 0, reg_lambda and "
                              "min_child_weight >= 0")
        if not 0 <= self.cull_fraction < 0.1:
            raise ConfigError(f"VoxelJones training: cull_fraction must be in [0, 0.1), got {self.cull_fraction}")
        if not 0 <= self.z_shift <= td.HEIGHT_MARGIN:
            raise ConfigError(f"VoxelJones training: z_shift must be in [0, {td.HEIGHT_MARGIN}], "
                              f"got {self.z_shift}")
        return replace(self, sequences=seqs, val_sequences=vals)


def training_config(frames_step: int, seed: int, options: dict[str, object]) -> TrainingConfig:
    """The validated :class:`TrainingConfig` of :func:`.training.train_voxeljones`'s arguments."""
    names = {f.name for f in fields(TrainingConfig)}
    unknown = sorted(set(options) - names)
    if unknown:
        raise ConfigError(f"VoxelJones training: unknown option(s) {unknown}; known: {sorted(names)}")
    return TrainingConfig(frames_step=frames_step, seed=seed, **options).validate()  # type: ignore[arg-type]
