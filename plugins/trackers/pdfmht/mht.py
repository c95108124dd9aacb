"""Hypothesis-oriented MHT for PDFMHT (``tracker.hypotheses=N > 1``; the authors' v1, SPEC §1.9).

Objects live in slots as in the single-hypothesis tracker; a *hypothesis* is a set of slots and a
cost (negative log weight). Each frame:

1. every prior hypothesis h gets the cost ``w_h + Σ_{i∈h} −log(1 − r_i·d_i·v_i)`` (the probability
   that all its objects are missed — the fusion code's "huge deal" term, needed because hypotheses
   holding different objects are compared; within one hypothesis it is a constant);
2. Murty's k-best over all hypotheses jointly (:func:`.murty.mht_k_best`; the tracker calls its compiled
   search :func:`.murty_search.k_best` directly, its inputs being its own) on the single-hypothesis
   cost matrix of SPEC §1.7 gives the N best (prior hypothesis, association) pairs;
3. every distinct child object — (slot, detection) updated, (slot, miss) missed, (new, detection)
   born — is computed once and shared by the posterior hypotheses that contain it;
4. children are pruned to ``n_objects`` by prune weight × Σ_h P(h)·[child ∈ h] (SPEC §1.9), and
   hypotheses with identical membership are merged.

The occupancy grid is shared by all hypotheses (as the authors'); track-based visibility uses the
best hypothesis's objects. Reports come from the best hypothesis. Labels are given at birth (as v1)
and inherited by every child, so a lineage keeps its label whichever hypothesis is best.

The per-hypothesis loops of steps 1, 3 and 4 are numba kernels (:mod:`.mht_kernels`, issue 17): as Python
loops they cost more than the filters they feed.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from plugins.trackers.pdfmht import heights, motion
from plugins.trackers.pdfmht.association import Measurements, association_cost
from plugins.trackers.pdfmht.integrator import Integrator
from plugins.trackers.pdfmht.mht_kernels import children, merge, miss_probability, priors, prune_keep, split_children
from plugins.trackers.pdfmht.murty_search import k_best
from plugins.trackers.pdfmht.params import PDFMHTParams
from plugins.trackers.pdfmht.slots import Slots


class HypothesisSet:
    """Prior hypotheses: costs ``(H,)`` and slot membership ``(H, K)``."""

    def __init__(self, n_hypotheses: int) -> None:
        self.n_hypotheses = n_hypotheses
        self.reset(0)

    def reset(self, capacity: int) -> None:
        """One empty hypothesis."""
        self.cost = np.zeros(1)
        self.members = np.zeros((1, capacity), bool)

    @property
    def best(self) -> int:
        """Index of the most likely hypothesis."""
        return int(np.argmin(self.cost))

    def probabilities(self) -> NDArray:
        """Normalised hypothesis probabilities."""
        w = np.exp(-(self.cost - self.cost.min()))
        return w / w.sum()


class MurtyMHT:
    """The MHT implementation of :class:`.association.Association` (module docstring, steps 1–4)."""

    def __init__(self, params: PDFMHTParams, rules: Integrator, slots: Slots, n_hypotheses: int | None = None) -> None:
        self.params, self.rules, self.slots = params, rules, slots
        self.hypotheses = HypothesisSet(params.hypotheses if n_hypotheses is None else n_hypotheses)

    def reset(self, capacity: int) -> None:
        """One empty hypothesis."""
        self.hypotheses.reset(capacity)

    def occluders(self, mask: NDArray) -> NDArray:
        """Only the best hypothesis's objects cast shadows."""
        return mask & self.hypotheses.members[self.hypotheses.best]

    def reported(self, cutoff: float) -> NDArray:
        """Slots of the best hypothesis whose existence·genuity passes the report cutoff."""
        return self.slots.reported_slots(cutoff, self.hypotheses.members[self.hypotheses.best])

    def update(self, z: Measurements, obj_vis: NDArray, range_bias: NDArray | None = None
               ) -> tuple[NDArray, NDArray]:
        """Steps 1–4 of the module docstring on ``self.slots`` in place; returns no single-association pairs.

        ``range_bias`` must be ``None``: fusion refuses ``hypotheses > 1`` (:class:`.multisensor.Fusion`).
        """
        s, hyps = self.slots, self.hypotheses
        alive = s.alive
        hyps.members &= alive[None, :]
        rows = np.flatnonzero(alive)
        cost, gated = association_cost(s, self.rules, rows, z, obj_vis)
        cost[gated] = np.inf
        member_rows, starts, weights = self._priors(rows, obj_vis)
        costs, hyp, row_to_col, _ = k_best(cost, member_rows, starts, weights, hyps.n_hypotheses)
        parent, det, membership = children(hyp, row_to_col, member_rows, starts, rows, self.params.n_objects,
                                           len(z.bev))
        if not len(costs):
            costs = np.zeros(1)
        new, weight = self._update_children(parent, det, z, obj_vis)
        self._prune_and_merge(new, weight, costs, membership)
        return np.zeros(0, np.int64), np.zeros(0, np.int64)

    def _priors(self, rows: NDArray, obj_vis: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        """Each prior hypothesis's rows and its cost plus the cost that all its objects are missed (step 1).

        As :func:`.mht_kernels.priors`: (member rows, their start per hypothesis, weights).
        """
        s, hyps = self.slots, self.hypotheses
        survive, row_of_slot = miss_probability(s.exist, s.detectability, obj_vis, rows)
        return priors(hyps.members, row_of_slot, -np.log(survive), hyps.cost)  # numpy's log (see association_cost)

    def _update_children(self, parent: NDArray, det: NDArray, z: Measurements, obj_vis: NDArray
                         ) -> tuple[Slots, NDArray]:
        """Every child computed from its parent (step 3), and its pruning weight before hypothesis support."""
        p, rules = self.params, self.rules
        source, matched, missed, new = split_children(parent, det)
        children = self.slots.take(source)
        weight = np.zeros(len(parent))
        if len(matched):
            motion.update_pairs(children.mean, children.cov, matched, det[matched], z.bev, z.noise, p.flip_tolerance)
            weight[matched] = rules.matched(children, matched, z.probability[det[matched]])
            heights.observe(children.outline, matched, z.outline, det[matched])
        if len(missed):
            rules.missed(children, missed, obj_vis[parent[missed]])
        new_det = det[new]
        new_exist = rules.new_existence(z.occupancy[new_det], z.probability[new_det])
        if len(new):
            motion.birth(children.mean, children.cov, new, z.bev[new_det], z.noise[new_det],
                         p.new_speed_variance, p.new_turn_variance)
            rules.born(children, new, new_exist, z.probability[new_det])
            heights.observe(children.outline, new, z.outline, new_det, born=True)
            children.label[new] = np.arange(children.next_label, children.next_label + len(new))
            children.next_label += len(new)
        weight[missed] = children.reported_score[missed]
        weight[new] = new_exist * z.probability[new_det]
        return children, weight

    def _prune_and_merge(self, children: Slots, weight: NDArray, costs: NDArray, membership: NDArray) -> None:
        """Prune children to the slot capacity by weight × hypothesis support (SPEC §1.9), write them back, merge."""
        hyps, k = self.hypotheses, self.params.n_objects
        support = np.exp(-(costs - costs.min())) @ membership
        keep = prune_keep(weight, support, children.exist, k)
        self.slots.assign(children.take(keep))
        hyps.cost, hyps.members = merge(membership, keep, costs, k)  # identical memberships: the cheapest stays

