"""Existence, genuity and detectability of each object: the paper's state augmentation (SPEC §1.5).

* **existence** r: probability the object exists (the standard tracker's only such number);
* **genuity** g: probability that an existing object is a genuine vehicle rather than a persistent
  false positive (paper §IV-B). Scores are averaged over the object's detections and a moving
  object is more likely genuine (false detections are static);
* **detectability** d: probability the detector *can* see the object now — a two-state Markov
  chain, so a miss makes the next miss more likely (paper §IV-A).

The reported score is r·g = P(exists and is a genuine vehicle).

Everything here is vectorised over object slots. The ablations are the parameters, not module
flags: ``genuity=False`` is the authors' NOFAKES (scores only scale the new-object existence) and
``detectability=False`` makes the detectability chain reset every step (misses independent).

Differences from the authors' code (SPEC §7.10): with ``genuity=False`` the new object's existence
is scaled by the detection *score*; the authors' code multiplied by ``msmt[2]``, the heading angle,
a bug — the code's own comment and the paper say the score was intended.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from plugins.trackers.pdfmht.params import PDFMHTParams
from plugins.trackers.pdfmht.slots import Slots


@njit(cache=True)
def predict_kernel(exist: NDArray, genuity: NDArray, detectability: NDArray, rms: NDArray, stationary: NDArray,
                    mean: NDArray, survival: float, false_survival: float, slope: float,
                    inner: NDArray, outer: NDArray, stationary_speed: float, min_stationary: float, a: float,
                    d_star: float) -> None:
    """:meth:`Integrator.predict` for every live slot, in place (SPEC §1.5 prediction steps 1–5).

    With ``false_survival < survival`` a false object is likelier to vanish than a genuine one, so
    surviving is evidence of genuineness: the score average m moves to m / (m + (1 − m)·s_f/s)
    (the fused code's rule, SPEC §5.5) and the existence to r·(g·s + (1 − g)·s_f). Equal survivals
    (the default) change nothing.
    """
    ratio_false = false_survival / survival
    for k in range(exist.shape[0]):
        r = exist[k]
        if r <= 0.0:
            continue
        x, y, speed = mean[k, 0], mean[k, 1], mean[k, 5]
        if ratio_false < 1.0:  # Bayes over "genuine or false": r·g keeps only the genuine survival s
            g_old = genuity[k]
            surv = g_old * survival + (1.0 - g_old) * false_survival
            r *= surv
            genuity[k] = g_old * survival / max(surv, 1e-12)
            rms[k] = rms[k] / max(rms[k] + (1.0 - rms[k]) * ratio_false, 1e-12)
        else:
            r *= survival
        if not (inner[0] <= x <= inner[1] and abs(y) <= slope * x + inner[2]):
            r *= 0.5
        if not (outer[0] <= x <= outer[1] and abs(y) <= slope * x + outer[2]):
            r = 0.0
        s = max(min(stationary[k], stationary_speed / max(abs(speed), stationary_speed)), min_stationary)
        m = rms[k]
        g = m / max(m + (1.0 - m) * s, 1e-12)
        # Keep P(exists ∧ genuine) for uncertain objects: multiply the existence odds by g_old / g_new.
        ratio = genuity[k] / max(g, 1e-12)
        r = r * ratio / max(1.0 - r + r * ratio, 1e-12)
        exist[k] = r
        stationary[k] = s
        genuity[k] = g
        detectability[k] = detectability[k] * (1.0 - a) + d_star * a


@njit(cache=True)
def miss_odd(r: float, d: float, v: float) -> float:
    """A of the association cost, one object (existence r, detectability d, visibility v): see Integrator.miss_odds.
    """
    rd = r * d
    if rd <= 0.0:
        return 25.0
    return min(max(-math.log(rd / max(1.0 - rd * v, 1e-300)), -25.0), 25.0)


@njit(cache=True)
def _miss_odds_kernel(exist: NDArray, detectability: NDArray, slots: NDArray, visibility: NDArray) -> NDArray:
    out = np.empty(slots.shape[0])
    for a in range(slots.shape[0]):
        out[a] = miss_odd(exist[slots[a]], detectability[slots[a]], visibility[a])
    return out


@njit(cache=True)
def matched_kernel(exist: NDArray, genuity: NDArray, detectability: NDArray, count: NDArray, rms: NDArray,
                    stationary: NDArray, slots: NDArray, probability: NDArray, use_genuity: bool,
                    window: int, weights: NDArray) -> None:
    """:meth:`Integrator.matched` in place; ``weights`` gets each slot's prune weight from its prior genuity."""
    for a in range(slots.shape[0]):
        k = slots[a]
        g, q = genuity[k], probability[a]
        den = g * q + (1 - g) * (1 - q)
        weights[a] = g * q / (den if not den < 1e-12 else 1e-12)  # np.maximum(den, 1e-12), NaN kept
        p = q if use_genuity else 1.0
        n, m = count[k], rms[k]
        if n < window:  # running RMS of the scores, then an exponential 0.9 / 0.1 average
            m = math.sqrt((m * m * n + p * p) / (n + 1.0))
        else:
            m = math.sqrt(0.9 * m * m + 0.1 * p * p)
        rms[k] = m
        genuity[k] = m / max(m + (1.0 - m) * stationary[k], 1e-12)
        exist[k] = 1.0  # single-hypothesis conditioning on the association (SPEC §7.5)
        detectability[k] = 1.0
        count[k] = n + 1.0


@njit(cache=True)
def born_kernel(exist: NDArray, genuity: NDArray, rms: NDArray, detectability: NDArray, count: NDArray,
                 stationary: NDArray, slots: NDArray, existence: NDArray, probability: NDArray,
                 use_genuity: bool) -> None:
    """:meth:`Integrator.born` in place."""
    for a in range(slots.shape[0]):
        k = slots[a]
        exist[k] = existence[a]
        genuity[k] = probability[a] if use_genuity else 1.0
        rms[k] = probability[a] if use_genuity else 1.0
        detectability[k] = 1.0
        count[k] = 1.0
        stationary[k] = 1.0


@njit(cache=True)
def missed_kernel(exist: NDArray, detectability: NDArray, slots: NDArray, visibility: NDArray) -> None:
    for a in range(slots.shape[0]):
        k = slots[a]
        r, d, v = exist[k], detectability[k], visibility[a]
        dv = d * v
        exist[k] = r * (1.0 - dv) / max(1.0 - r * dv, 1e-12)  # paper eq. (existence after a miss)
        detectability[k] = d * (1.0 - v) / max(1.0 - dv, 1e-12)  # paper §IV-A detectability posterior


class Integrator:
    """The update rules of existence, genuity and detectability, applied to a :class:`.slots.Slots` record.

    The rules hold only the parameters: the state is the record passed in, so the MHT can apply the
    same rules to its child objects (a record of another capacity).
    """

    def __init__(self, params: PDFMHTParams) -> None:
        self.params = params
        p = params
        a = p.detectability_timestep_ratio if p.detectability else p.no_detectability_ratio
        #: the constant arguments of :func:`predict_kernel` after the slot arrays (made once, not per frame)
        self.predict_constants = (p.survival, min(p.false_survival, p.survival), p.roi_slope,
                                  np.asarray(p.roi_inner, np.float64), np.asarray(p.roi_outer, np.float64),
                                  p.stationary_speed, p.min_stationaryness, a, p.detectability_steady_state)

    def predict(self, s: Slots) -> None:
        """Survival, region-of-interest decay, motion-based genuity and the detectability chain of every slot.

        Uses the predicted means (current ego frame) of ``s``.
        """
        predict_kernel(s.exist, s.genuity, s.detectability, s.score_rms, s.stationary, s.mean, *self.predict_constants)

    def miss_odds(self, s: Slots, slots: NDArray, visibility: NDArray, detectability: NDArray | None = None
                  ) -> NDArray:
        """A_i of the association cost for ``slots``: −log[r·d / (1 − r·d·v)], clipped to ±25 (SPEC §1.7).

        ``detectability`` replaces the (camera or single-sensor) chain, e.g. a laser's in fusion.
        """
        d = s.detectability if detectability is None else detectability
        return _miss_odds_kernel(s.exist, d, slots, visibility)

    def matched(self, s: Slots, slots: NDArray, probability: NDArray) -> NDArray:
        """Objects ``slots`` were associated with detections of ``probability`` (SPEC §1.5).

        Returns their pruning weights (:meth:`prune_weight_match`), computed from the genuity *before*
        this update: the weight is the posterior genuity odds given this detection, so computing it
        from the already-updated genuity counted the detection's score twice (issue 15).
        """
        weights = np.empty(len(slots))  # prune_weight_match, computed in the kernel before each update
        matched_kernel(s.exist, s.genuity, s.detectability, s.count, s.score_rms, s.stationary,
                        slots, np.ascontiguousarray(probability, np.float64), self.params.genuity,
                        self.params.rms_window, weights)
        return weights

    def missed(self, s: Slots, slots: NDArray, visibility: NDArray, detectability: NDArray | None = None) -> None:
        """Objects ``slots`` were not detected; ``visibility`` is their probability of being in view.

        ``detectability`` (updated in place) replaces the default chain, e.g. a laser's in fusion.
        """
        d = s.detectability if detectability is None else detectability
        missed_kernel(s.exist, d, slots, visibility)

    def new_existence(self, occupancy: NDArray, probability: NDArray) -> NDArray:
        """Existence of objects born from detections in tiles of expected occupancy ``occupancy``."""
        q = self.params.exist_object_ratio
        r = q * occupancy / (q * occupancy + (1.0 - q))
        return r if self.params.genuity else r * probability

    def born(self, s: Slots, slots: NDArray, existence: NDArray, probability: NDArray) -> None:
        """Start objects in ``slots`` (existence from :meth:`new_existence`)."""
        born_kernel(s.exist, s.genuity, s.score_rms, s.detectability, s.count, s.stationary, slots,
                     np.ascontiguousarray(existence, np.float64), np.ascontiguousarray(probability, np.float64),
                     self.params.genuity)

    def prune_weight_match(self, s: Slots, slots: NDArray, probability: NDArray) -> NDArray:
        """Pruning weight of a matched object (SPEC §1.7): posterior genuity of the match, from the prior genuity
        (call before the update; :meth:`matched` does and returns it)."""
        g = s.genuity[slots]
        return g * probability / np.maximum(g * probability + (1 - g) * (1 - probability), 1e-12)
