"""95 % bootstrap intervals of a run's MOTA / HOTA and of paired differences between runs, with verdicts.

Every run stores the sums behind its MOTA and HOTA per scene and per block of frames
(``metrics.json["per_scene_sums"]``, ``["per_block"]``; :mod:`framework.evaluation.units`). A bootstrap resample
draws units with replacement, sums their counts with the multiplicity drawn and recomputes the metric
from the sums (MOTA and HOTA are ratios of sums, so this is exactly how the run's own number is made
from all its units). The 95 % interval is the 2.5 and 97.5 percentiles of :data:`N_BOOT` resamples.

**Which units.** Scenes, when a run has at least :data:`~framework.evaluation.units.MIN_SCENES`
(the paper's ten). Scenes are the independent units of KITTI tracking: different drives, places and
traffic. Frames are not: the same cars stay in view for tens to hundreds of frames and detector
failures persist (the very subject of the paper), so resampling frames would pretend thousands of
independent observations and give intervals several times too narrow. A scene interval answers "how
different could the number be on ten other scenes like these". With fewer scenes (the real-against-
simulated table scores scene 0 alone) the units are blocks of
:data:`~framework.evaluation.units.BLOCK_FRAMES` frames, resampled within each scene. A block interval
only says how much the number depends on which stretches *of these scenes* were scored; it ignores
dependence between neighbouring blocks (cars seen in both) and is therefore optimistic. Tables say which
units each interval used. Units are drawn within strata (:func:`strata`) that also separate units with
and without scored ground truth, so a resample keeps the scene's share of empty road.

**Paired differences.** Two runs on the same scenes and frames are compared by resampling the *same*
units for both (one weight matrix) and taking the difference in each resample. Scene difficulty is
shared by both runs and cancels, so a paired interval is much narrower than the two separate intervals
suggest; a difference of a run with itself is exactly 0 in every resample.

**Verdict** against the paper's claim (:func:`verdict`): *supported* when the interval excludes 0 on the
side the paper claims, *contradicted* when it excludes 0 on the other side, *not significant* otherwise.
When the paper claims *no* effect (sign 0; it says of PointRCNN that "the addition of a detectability
feature is not shown to impact this tracker"), an interval that excludes 0 either way is *contradicted*
and one that contains 0 is *not significant* — consistent with the paper, but a null result cannot prove
the absence of an effect; the interval shows how large an effect remains possible.

**n_boot = 10 000** (:data:`N_BOOT`). The Monte-Carlo error of a percentile shrinks as 1/√B. Measured
over 20 seeds on the PointRCNN runs of the paper's scenes, the standard deviation of an interval end is
0.03–0.19 MOTA points at B = 2000 (largest for PDFMHT − w/o genuity, whose scenes differ most) and
0.002–0.07 at B = 10 000 — below the half-step of the one decimal the tables print, so a printed end
rarely moves with the seed, and a verdict only when an interval end lies within about 0.1 of 0. A
resample is one row of a (B, n_units) integer weight matrix; the metric of all B resamples is that
matrix times the (n_units, …) count arrays, with no Python loop over resamples: about 20 ms per
interval for ten scenes. The seed (:data:`SEED` = 0) makes every table reproducible byte for byte.

The percentile interval with ten clusters is somewhat narrow (it ignores the n/(n−1) variance factor and
the uncertainty of the run's fixed score threshold); read "supported" near the edge with that in mind.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from framework.evaluation.units import HOTA_FIELDS, MIN_SCENES, hota_from_sums, mota_from_counts

N_BOOT = 10_000
SEED = 0
LEVEL = 0.95
#: Metrics an interval can be computed for.
KEYS = ("mota", "hota", "deta", "assa")
SUPPORTED, CONTRADICTED, NOT_SIGNIFICANT = "supported", "contradicted", "not significant"


@dataclass(frozen=True)
class Interval:
    """A run's number with its 95 % bootstrap interval over ``n_units`` ``units`` ("scenes" or "blocks")."""

    estimate: float
    low: float
    high: float
    units: str
    n_units: int

    def text(self, digits: int = 1) -> str:
        """``[low, high]`` rounded as the tables print."""
        return f"[{self.low:.{digits}f}, {self.high:.{digits}f}]"


@dataclass(frozen=True)
class Difference(Interval):
    """``a − b`` with its paired interval and the verdict against the paper's claimed sign."""

    claimed_sign: int = 1
    verdict: str = NOT_SIGNIFICANT

    def text(self, digits: int = 1) -> str:
        return f"[{self.low:+.{digits}f}, {self.high:+.{digits}f}]"


def verdict(low: float, high: float, claimed_sign: int) -> str:
    """*supported* / *contradicted* / *not significant* of an interval against a claimed sign (+1, −1 or 0)."""
    if claimed_sign == 0:
        return CONTRADICTED if low > 0 or high < 0 else NOT_SIGNIFICANT
    low, high = (low, high) if claimed_sign > 0 else (-high, -low)
    if low > 0:
        return SUPPORTED
    if high < 0:
        return CONTRADICTED
    return NOT_SIGNIFICANT


def _units(metrics: dict[str, Any], key: str) -> tuple[str, dict[str, Any]] | None:
    """("scenes" | "blocks", the unit columns) a run's interval of ``key`` resamples, or None without counts."""
    if key not in KEYS:
        raise ValueError(f"no interval for {key!r}; one of {', '.join(KEYS)}")
    scenes = metrics.get("per_scene_sums", metrics.get("per_scene"))  # runs before per-scene results: per_scene
    blocks = metrics.get("per_block")
    needs = ("n_gt", "tp", "fp", "ids") if key == "mota" else HOTA_FIELDS
    if isinstance(scenes, dict) and len(scenes.get("sequence", [])) >= MIN_SCENES:
        return ("scenes", scenes) if _complete(scenes, needs) else None
    if isinstance(blocks, dict) and _complete(blocks, needs):
        return "blocks", blocks
    return None


def _complete(units: dict[str, Any], needs: tuple[str, ...]) -> bool:
    """Whether ``units`` has every column of ``needs`` (and the unit identity) as finite numbers, one per unit."""
    try:
        n = len(units["sequence"])
        columns = [np.asarray(units[k], np.float64) for k in ("sequence", "first_frame", "end_frame", *needs)]
    except (KeyError, TypeError, ValueError):
        return False
    return n > 0 and all(len(c) == n and c.ndim in (1, 2) and np.isfinite(c).all() for c in columns)


def _identity(units: dict[str, Any]) -> tuple:
    """What must agree for two runs' units to be the same units."""
    return (*(tuple(units[k]) for k in ("sequence", "first_frame", "end_frame", "n_gt")), units.get("block_frames"))


def bootstrap_weights(strata: NDArray, n_boot: int = N_BOOT, seed: int = SEED) -> NDArray[np.int64]:
    """``(n_boot, n_units)`` multiplicities: each resample draws, within each stratum, as many units as it has.

    ``strata`` labels each unit (all equal: plain bootstrap over the units). Multinomial counts with equal
    probabilities are the same distribution as drawing indices with replacement, at a fraction of the memory.
    """
    strata = np.ascontiguousarray(strata, np.int64)
    return _cached_weights(strata.tobytes(), n_boot, seed)


@functools.lru_cache(maxsize=64)
def _cached_weights(strata_bytes: bytes, n_boot: int, seed: int) -> NDArray[np.int64]:
    """:func:`bootstrap_weights`, drawn once per process for each (strata, n_boot, seed): a paper table asks
    for the same units' weights once per run and metric (read-only, so no caller can spoil the cache)."""
    strata = np.frombuffer(strata_bytes, np.int64)
    rng = np.random.default_rng(seed)
    weights = np.zeros((n_boot, len(strata)), np.int64)
    for stratum in dict.fromkeys(strata.tolist()):  # first-seen order: deterministic
        cols = np.flatnonzero(strata == stratum)
        weights[:, cols] = rng.multinomial(len(cols), np.full(len(cols), 1.0 / len(cols)), size=n_boot)
    weights.flags.writeable = False
    return weights


def strata(kind: str, units: dict[str, Any]) -> NDArray[np.int64]:
    """Stratum of each unit: whether it holds scored ground truth, and for blocks also their scene.

    Resampling within these strata keeps each scene's number of blocks and the number of units with and
    without scored cars fixed, so the denominator of MOTA cannot collapse: 100 of scene 0's 153 frames hold
    no scored car, and an unstratified resample of its blocks can draw (almost) only empty road, where a
    handful of false positives makes MOTA −500 %. Strata depend only on the labels and the frames, so two
    runs on the same units share them (the pairing).
    """
    has_gt = (np.asarray(units["n_gt"]) > 0).astype(np.int64)
    if kind == "scenes":
        return has_gt
    _, scene = np.unique(np.asarray(units["sequence"]), return_inverse=True)
    return 2 * scene.reshape(-1).astype(np.int64) + has_gt


def _weights(kind: str, units: dict[str, Any], n_boot: int, seed: int) -> NDArray[np.int64]:
    return bootstrap_weights(strata(kind, units), n_boot, seed)


def resampled(units: dict[str, Any], key: str, weights: NDArray[np.int64]) -> NDArray[np.float64]:
    """``key`` of each resample, recomputed from the units' sums weighted by one row of ``weights``."""
    if key == "mota":
        sums = [weights @ np.asarray(units[k], np.int64) for k in ("n_gt", "tp", "fp", "ids")]
        return mota_from_counts(*sums)
    tp, fn, fp = (weights @ np.asarray(units[k], np.int64) for k in HOTA_FIELDS[:3])
    assa = weights.astype(np.float64) @ np.asarray(units["hota_assa_sum"], np.float64)
    return hota_from_sums(tp, fn, fp, assa, key=key)


def _percentiles(values: NDArray[np.float64]) -> tuple[float, float]:
    tail = 100.0 * (1.0 - LEVEL) / 2.0
    low, high = np.percentile(values, [tail, 100.0 - tail])
    return float(low), float(high)


def interval(metrics: dict[str, Any], key: str, n_boot: int = N_BOOT, seed: int = SEED) -> Interval | None:
    """95 % bootstrap interval of ``metrics[key]`` over scenes (blocks for a run of few scenes); None without counts.

    A run written before per-unit counts existed has no interval: never a made-up one.
    """
    found = _units(metrics, key)
    if found is None or key not in metrics:
        return None
    kind, units = found
    estimate = float(metrics[key])
    low, high = _percentiles(resampled(units, key, _weights(kind, units, n_boot, seed)))
    return Interval(estimate, low, high, kind, len(units["sequence"]))


def paired_difference(metrics_a: dict[str, Any], metrics_b: dict[str, Any], key: str, claimed_sign: int = 1,
                      n_boot: int = N_BOOT, seed: int = SEED) -> Difference | None:
    """``metrics_a[key] − metrics_b[key]`` with a paired 95 % interval (the same resampled units for both runs).

    None when either run has no per-unit counts or the two runs were not scored on the same units (other
    scenes, frames or block length): unpaired runs get no interval here, never a fake one.
    """
    found_a, found_b = _units(metrics_a, key), _units(metrics_b, key)
    if found_a is None or found_b is None or found_a[0] != found_b[0] or key not in metrics_a or key not in metrics_b:
        return None
    (kind, units_a), (_, units_b) = found_a, found_b
    if _identity(units_a) != _identity(units_b):
        return None
    weights = _weights(kind, units_a, n_boot, seed)
    est_a, est_b = float(metrics_a[key]), float(metrics_b[key])
    low, high = _percentiles(resampled(units_a, key, weights) - resampled(units_b, key, weights))
    return Difference(est_a - est_b, low, high, kind, len(units_a["sequence"]), claimed_sign,
                      verdict(low, high, claimed_sign))
