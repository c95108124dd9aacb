"""Association of a camera batch with the objects, and the updates it implies (SPEC §1.7–1.9).

Two implementations of one interface, :class:`Association`: :class:`SingleHypothesis` here (Hungarian on
the cost of SPEC §1.7, the paper's tracker) and :class:`.mht.MurtyMHT` (Murty's k-best over hypotheses,
``tracker.hypotheses > 1``). Both read the same cost (:func:`association_cost`) and apply the same
integrator rules to the one state record (:class:`.slots.Slots`), so the tracker loop does not know
which one runs.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Protocol

import numpy as np
from numba import njit
from numpy.typing import NDArray

from framework.assignment import linear_sum_assignment
from plugins.trackers.pdfmht import heights, integrator, lapack, motion
from plugins.trackers.pdfmht.integrator import Integrator, miss_odd
from plugins.trackers.pdfmht.params import PDFMHTParams
from plugins.trackers.pdfmht.slots import Slots


class Measurements(NamedTuple):
    """One camera batch after filtering: boxes ``(N, 5)``, probabilities, noise ``(N, 5, 5)``, tile occupancy."""

    bev: NDArray
    probability: NDArray
    noise: NDArray
    occupancy: NDArray
    outline: NDArray | None = None  # (N, 6) z, half height, image box of :mod:`.heights`, or None


class Association(Protocol):
    """How a camera batch updates the objects; :meth:`reported` says which objects the tracker reports."""

    def reset(self, capacity: int) -> None:
        """A new sequence."""

    def update(self, z: Measurements, obj_vis: NDArray, range_bias: NDArray | None = None
               ) -> tuple[NDArray, NDArray]:
        """Associate and update; returns (matched slots, their detection columns) of the best association."""

    def occluders(self, mask: NDArray) -> NDArray:
        """``mask`` restricted to the objects that cast shadows (track-based visibility)."""

    def reported(self, cutoff: float) -> NDArray:
        """Slots to report: alive, existence·genuity above ``cutoff``."""


@njit(cache=True)
def _cost_kernel(mean: NDArray, cov: NDArray, rows: NDArray, bev: NDArray, noise: NDArray, exist: NDArray,
                 detectability: NDArray, obj_vis: NDArray, log_new_mass: NDArray, gate2: float, flip_tolerance: float,
                 flip_cost: float, offset: float, negative_only: bool) -> tuple[NDArray, NDArray]:
    """(cost, gated) of :func:`association_cost` from the "new or false" log-mass: one pass over the pairs.

    Each term is computed as before the fusion (issue 17), in the same order: nll + A_i, then + the new term
    log(mass) − peak NLL + offset; gated pairs get :data:`.motion.GATED`. With ``negative_only``, a pair whose
    cost is certainly not negative (:func:`.motion.pair_nll_floor` in its place already gives a cost ≥ 0) is
    not solved for: its entry is 0.0 and its gated flag False.
    """
    n, m = rows.shape[0], bev.shape[0]
    nll_new = motion.peak_nll_of_doubled_noise(noise)
    new = np.empty(m)
    for b in range(m):
        new[b] = log_new_mass[b] - nll_new[b] + offset
    cost = np.empty((n, m))
    gated = np.empty((n, m), np.bool_)
    work = np.empty((4, 5, 5))
    pivots = np.empty(5, lapack.F_INT)
    d = work[3, 0]
    for a in range(n):
        k = rows[a]
        miss = miss_odd(exist[k], detectability[k], obj_vis[k])
        for b in range(m):
            out_of_gate, flipped, logdet = motion.pair_factor(mean, cov, k, bev, noise, b, work, gate2,
                                                              flip_tolerance)
            if out_of_gate:
                nll = motion.GATED
            elif (negative_only and math.isfinite(d[0] + d[1] + d[2] + d[3] + d[4])
                  and motion.pair_nll_floor(logdet, flipped, flip_cost) + miss + new[b] >= 0.0):
                gated[a, b] = False
                cost[a, b] = 0.0
                continue
            else:
                nll = motion.pair_quadratic(work, pivots, logdet, flipped, flip_cost)
            gated[a, b] = nll >= motion.GATED
            cost[a, b] = motion.GATED if gated[a, b] else nll + miss + new[b]
    return cost, gated


def association_cost(s: Slots, rules: Integrator, rows: NDArray, z: Measurements, obj_vis: NDArray,
                     range_bias: NDArray | None = None, negative_only: bool = False) -> tuple[NDArray, NDArray]:
    """Association cost of SPEC §1.7 (relative to "missed" and "new or false") of objects ``rows``, and gated pairs.

    ``range_bias (n_objects,)``: the camera's multiplicative range bias per object (fusion,
    SPEC §5.1): the object is compared with a detection as if it stood at b·(x, y).
    ``negative_only``: only the negative entries need be exact, every other entry may be 0.0 with its gated flag
    False (:func:`_cost_kernel`); the single hypothesis clips the cost at 0, so it cannot tell (:func:`best_pairs`).
    The logarithm of the new mass stays numpy's (its vectorised log differs in the last bit from the C
    library's that numba calls); everything else is one kernel (:func:`_cost_kernel`).
    """
    p = rules.params
    mean, cov = s.mean, s.cov
    if range_bias is not None:
        mean, cov = motion.scale_position(mean, cov, range_bias)
    q = p.exist_object_ratio
    # x · 1.0 is x for every float, so with genuity the product by 1 is skipped
    new_mass = (q * z.occupancy if p.genuity else q * z.occupancy * z.probability) + (1.0 - q)
    return _cost_kernel(mean, cov, rows, z.bev, z.noise, s.exist, s.detectability, obj_vis, np.log(new_mass),
                        p.gate_sigma ** 2, p.flip_tolerance, p.flip_cost, p.match_nll_offset, negative_only)


@njit(cache=True)
def _separate_negatives(cost: NDArray) -> tuple[NDArray, NDArray, bool]:
    """(rows, columns) of the negative entries of ``cost`` in row order, and whether they share no row or column.

    Also False when ``cost`` holds a NaN or an infinity (scipy then decides: it refuses such matrices), or a
    negative entry so close to 0 against the others (below 1e-9 of their sum) that rounding in scipy's dual
    variables could hide it (:func:`best_pairs`).
    """
    n, m = cost.shape
    row_count = np.zeros(n, np.int64)
    col_count = np.zeros(m, np.int64)
    total = 0
    separate = True
    smallest = math.inf
    magnitude = 1.0
    for a in range(n):
        for b in range(m):
            c = cost[a, b]
            if not math.isfinite(c):
                separate = False
            elif c < 0.0:
                row_count[a] += 1
                col_count[b] += 1
                total += 1
                smallest = min(smallest, -c)
                magnitude -= c
                if row_count[a] > 1 or col_count[b] > 1:
                    separate = False
    if smallest < 1e-9 * magnitude:
        separate = False
    rows = np.empty(total, np.int64)
    cols = np.empty(total, np.int64)
    if separate:
        total = 0
        for a in range(n):
            for b in range(m):
                if cost[a, b] < 0.0:
                    rows[total] = a
                    cols[total] = b
                    total += 1
    return rows, cols, separate


def best_pairs(cost: NDArray) -> tuple[NDArray, NDArray]:
    """Hungarian on the cost clipped at 0; keep pairs with negative cost (SPEC §1.7).

    Shortcut (issue 17; 96 % of the PointRCNN frames): when no two negative entries share a row or a
    column, the kept pairs are exactly the negative entries, so scipy is not called. Why that is scipy's
    answer: every assignment of the clipped matrix costs at least the sum of all its negative entries,
    and one that leaves out a negative entry costs strictly more (its other entries are 0 or of other
    rows and columns), while an assignment holding them all exists (a partial matching in a complete
    bipartite graph extends to a maximum one); so every optimal assignment holds all the negative
    entries, and its other pairs cost 0 and are dropped. scipy returns its pairs in row order, as here.
    That is exact arithmetic; scipy's floating-point duals could only miss a negative entry within rounding
    of 0 relative to the others' sum, and such a matrix goes to scipy (:func:`_separate_negatives`).
    """
    if cost.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    pair_rows, pair_cols, separate = _separate_negatives(cost)
    if separate:
        return pair_rows, pair_cols
    rows, cols = linear_sum_assignment(np.minimum(cost, 0.0))
    good = cost[rows, cols] < 0
    return rows[good], cols[good]


@njit(cache=True)
def _split(rows: NDArray, pair_rows: NDArray, pair_cols: NDArray, n_cols: int) -> tuple[NDArray, NDArray, NDArray]:
    """(matched slots, missed slots, unmatched detection columns) of an assignment of ``rows``, in one call."""
    matched = np.empty(pair_rows.shape[0], np.int64)
    is_missed = np.ones(rows.shape[0], np.bool_)
    is_new = np.ones(n_cols, np.bool_)
    for a in range(pair_rows.shape[0]):
        matched[a] = rows[pair_rows[a]]
        is_missed[pair_rows[a]] = False
        is_new[pair_cols[a]] = False
    missed = rows[is_missed]
    new = np.flatnonzero(is_new)
    return matched, missed, new


@njit(cache=True)
def _apply_kernel(mean: NDArray, cov: NDArray, exist: NDArray, genuity: NDArray, detectability: NDArray,
                  count: NDArray, rms: NDArray, stationary: NDArray, label: NDArray, bias: NDArray, rows: NDArray,
                  pair_rows: NDArray, pair_cols: NDArray, bev: NDArray, noise: NDArray, probability: NDArray,
                  occupancy: NDArray, obj_vis: NDArray, constants: NDArray, use_genuity: bool, window: int,
                  matched: NDArray, missed: NDArray, new_cols: NDArray, weights: NDArray, new_exist: NDArray,
                  born: NDArray) -> int:
    """Everything :meth:`SingleHypothesis.update` does after the assignment, in its order, in one call (issue 17).

    Fills ``matched`` / ``missed`` / ``new_cols`` (:func:`_split`), applies the Kalman updates
    (:func:`.motion.update_pairs`), the matched and missed rules (``weights`` gets the prune weights),
    fills ``new_exist`` (:meth:`.integrator.Integrator.new_existence`) and, when the new objects fit in the
    free slots, starts them there (:meth:`SingleHypothesis._birth` but the lasers). ``constants`` is
    (flip tolerance, exist_object_ratio, new speed variance, new turn variance). Returns the number of
    objects started, or −1 when they do not fit (nothing started: the caller prunes first); ``born`` gets
    the slots they were started in, in ``new_cols`` order.
    """
    flip_tolerance, q, speed_variance, turn_variance = constants[0], constants[1], constants[2], constants[3]
    is_missed = np.ones(rows.shape[0], np.bool_)
    is_new = np.ones(bev.shape[0], np.bool_)
    for a in range(pair_rows.shape[0]):
        matched[a] = rows[pair_rows[a]]
        is_missed[pair_rows[a]] = False
        is_new[pair_cols[a]] = False
    n = 0
    for a in range(rows.shape[0]):
        if is_missed[a]:
            missed[n] = rows[a]
            n += 1
    n = 0
    for b in range(bev.shape[0]):
        if is_new[b]:
            new_cols[n] = b
            n += 1
    if matched.shape[0]:
        motion.update_pairs(mean, cov, matched, pair_cols, bev, noise, flip_tolerance)
        integrator.matched_kernel(exist, genuity, detectability, count, rms, stationary, matched,
                                  probability[pair_cols], use_genuity, window, weights)
    if missed.shape[0]:
        integrator.missed_kernel(exist, detectability, missed, obj_vis[missed])
    n_new = new_cols.shape[0]
    if n_new == 0:
        return 0
    for a in range(n_new):  # Integrator.new_existence, term by term as numpy evaluates it
        o = occupancy[new_cols[a]]
        r = q * o / (q * o + (1.0 - q))
        new_exist[a] = r if use_genuity else r * probability[new_cols[a]]
    free = np.empty(n_new, np.int64)
    n = 0
    for k in range(exist.shape[0]):
        if not exist[k] > 0:
            if n == n_new:
                break
            free[n] = k
            n += 1
    if n < n_new:
        return -1
    born[:n_new] = free
    motion.birth(mean, cov, free, bev[new_cols], noise[new_cols], speed_variance, turn_variance)
    for a in range(n_new):
        label[free[a]] = 0
    integrator.born_kernel(exist, genuity, rms, detectability, count, stationary, free, new_exist,
                           probability[new_cols], use_genuity)
    for a in range(n_new):
        if new_exist[a] <= 0:
            exist[free[a]] = 0.0
        bias[free[a]] = 1.0
    return n_new


class SingleHypothesis:
    """The paper's single-hypothesis association (SPEC §1.7): one best assignment per frame."""

    def __init__(self, params: PDFMHTParams, rules: Integrator, slots: Slots) -> None:
        self.params, self.rules, self.slots = params, rules, slots
        self._constants = np.array([params.flip_tolerance, params.exist_object_ratio, params.new_speed_variance,
                                    params.new_turn_variance], np.float64)

    def reset(self, capacity: int) -> None:
        """Nothing is remembered between frames."""

    def occluders(self, mask: NDArray) -> NDArray:
        """Every object casts its shadow."""
        return mask

    def reported(self, cutoff: float) -> NDArray:
        """Alive slots with existence·genuity above ``cutoff``."""
        return self.slots.reported_slots(cutoff)

    def update(self, z: Measurements, obj_vis: NDArray, range_bias: NDArray | None = None
               ) -> tuple[NDArray, NDArray]:
        """Association and every update of one batch; returns (matched slots, their columns).

        With ``range_bias`` (fusion), a matched detection updates its object as the debiased
        measurement z/b with noise R/b² (the same likelihood as comparing b·x with z).
        """
        s, rules = self.slots, self.rules
        rows = s.live_slots()
        cost, _ = association_cost(s, rules, rows, z, obj_vis, range_bias, negative_only=True)
        pair_rows, pair_cols = best_pairs(cost)
        if range_bias is not None or s.lasers:
            return self._apply(rows, pair_rows, pair_cols, z, obj_vis, range_bias)
        k, m = len(pair_rows), len(z.bev)
        matched_slots, missed_slots, new_cols = np.empty(k, np.int64), np.empty(len(rows) - k, np.int64), np.empty(
            m - k, np.int64)
        match_weights, new_exist, born = np.empty(k), np.empty(m - k), np.empty(m - k, np.int64)
        started = _apply_kernel(s.mean, s.cov, s.exist, s.genuity, s.detectability, s.count, s.score_rms,
                                s.stationary, s.label, s.bias, rows, pair_rows, pair_cols, z.bev, z.noise,
                                z.probability, z.occupancy, obj_vis, self._constants, self.params.genuity,
                                self.params.rms_window, matched_slots, missed_slots, new_cols, match_weights,
                                new_exist, born)
        if started < 0:  # more new objects than free slots: prune, then start the survivors
            new_cols, new_exist = self._prune(new_cols, new_exist, z.probability, matched_slots, missed_slots,
                                              match_weights)
            slots = s.free_slots()[: len(new_cols)]
            if len(slots):
                self._birth(slots, z, new_cols, new_exist)
        else:
            heights.observe(s.outline, born, z.outline, new_cols, born=True)
        heights.observe(s.outline, matched_slots, z.outline, pair_cols)
        return matched_slots, pair_cols

    def _apply(self, rows: NDArray, pair_rows: NDArray, pair_cols: NDArray, z: Measurements, obj_vis: NDArray,
               range_bias: NDArray | None) -> tuple[NDArray, NDArray]:
        """The updates of an assignment step by step (what :func:`_apply_kernel` fuses): the path of the fusion
        (``range_bias``, laser detectability chains) and the reference the kernel is tested against."""
        p, s, rules = self.params, self.slots, self.rules
        matched_slots, missed_slots, new_cols = _split(rows, pair_rows, pair_cols, len(z.bev))

        # Matched and missed updates (existing slots, in place).
        match_weights = None
        if len(matched_slots):
            if range_bias is not None:
                bev, r = motion.unscale_measurement(z.bev[pair_cols], z.noise[pair_cols], range_bias[matched_slots])
                motion.update(s.mean, s.cov, matched_slots, bev, r, p.flip_tolerance)
            else:
                motion.update_pairs(s.mean, s.cov, matched_slots, pair_cols, z.bev, z.noise, p.flip_tolerance)
            match_weights = rules.matched(s, matched_slots, z.probability[pair_cols])
        if len(missed_slots):
            rules.missed(s, missed_slots, obj_vis[missed_slots])
        heights.observe(s.outline, matched_slots, z.outline, pair_cols)
        if len(new_cols) == 0:  # every detection matched: no birth, no pruning
            return matched_slots, pair_cols
        new_exist = rules.new_existence(z.occupancy[new_cols], z.probability[new_cols])
        free = s.free_slots()
        if len(new_cols) > len(free):
            new_cols, new_exist = self._prune(new_cols, new_exist, z.probability, matched_slots, missed_slots,
                                              match_weights)
            free = s.free_slots()
        slots = free[: len(new_cols)]
        if len(slots):
            self._birth(slots, z, new_cols, new_exist)
        return matched_slots, pair_cols

    def _prune(self, new_cols: NDArray, new_exist: NDArray, probability: NDArray, matched_slots: NDArray,
               missed_slots: NDArray, match_weights: NDArray | None) -> tuple[NDArray, NDArray]:
        """When the new objects do not fit in the free slots, keep the ``n_objects`` of highest weight (SPEC §1.7)."""
        p, s = self.params, self.slots
        if len(new_cols) <= len(s.free_slots()):
            return new_cols, new_exist
        weights_new = new_exist * probability[new_cols]
        weights_old = np.zeros(p.n_objects)
        if len(matched_slots):
            weights_old[matched_slots] = match_weights
        weights_old[missed_slots] = s.reported_score[missed_slots]
        alive = np.flatnonzero(s.alive)
        everything = np.concatenate([weights_old[alive], weights_new])
        keep = np.argsort(-everything, kind="stable")[: p.n_objects]
        keep_old = np.zeros(len(alive), bool)
        keep_old[keep[keep < len(alive)]] = True
        s.kill(alive[~keep_old])
        kept_new = np.sort(keep[keep >= len(alive)] - len(alive))
        return new_cols[kept_new], new_exist[kept_new]

    def _birth(self, slots: NDArray, z: Measurements, cols: NDArray, existence: NDArray) -> None:
        """New objects, unlabelled until first reported, unbiased and fully detectable by every laser."""
        p, s = self.params, self.slots
        motion.birth(s.mean, s.cov, slots, z.bev[cols], z.noise[cols], p.new_speed_variance, p.new_turn_variance)
        s.label[slots] = 0
        heights.observe(s.outline, slots, z.outline, cols, born=True)
        self.rules.born(s, slots, existence, z.probability[cols])
        s.kill(slots[existence <= 0])
        s.bias[slots] = 1.0
        for d in s.lasers.values():
            d[slots] = 1.0
