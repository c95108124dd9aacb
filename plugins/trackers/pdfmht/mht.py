"""Hypothesis-oriented MHT for PDFMHT (``tracker.hypotheses=N > 1``; the authors' v1, SPEC §1.9).

Objects live in slots as in the single-hypothesis tracker; a *hypothesis* is a set of slots and a
cost (negative log weight). Each frame:

1. every prior hypothesis h gets the cost ``w_h + Σ_{i∈h} −log(1 − r_i·d_i·v_i)`` (the probability
   that all its objects are missed — the fusion code's "huge deal" term, needed because hypotheses
   holding different objects are compared; within one hypothesis it is a constant);
2. Murty's k-best over all hypotheses jointly (:func:`.murty.mht_k_best`) on the single-hypothesis
   cost matrix of SPEC §1.7 gives the N best (prior hypothesis, association) pairs;
3. every distinct child object — (slot, detection) updated, (slot, miss) missed, (new, detection)
   born — is computed once and shared by the posterior hypotheses that contain it;
4. children are pruned to ``n_objects`` by prune weight × Σ_h P(h)·[child ∈ h] (SPEC §1.9), and
   hypotheses with identical membership are merged.

The occupancy grid is shared by all hypotheses (as the authors'); track-based visibility uses the
best hypothesis's objects. Reports come from the best hypothesis. Labels are given at birth (as v1)
and inherited by every child, so a lineage keeps its label whichever hypothesis is best.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from plugins.trackers.pdfmht import motion
from plugins.trackers.pdfmht.murty import mht_k_best

INTEGRATOR_FIELDS = ("exist", "genuity", "detectability", "count", "score_rms", "stationary")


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


def associate_and_update(tracker, bev: NDArray, probability: NDArray, noise: NDArray,
                         occupancy: NDArray, obj_vis: NDArray) -> None:
    """The MHT version of :meth:`PDFMHT._associate_and_update` (updates ``tracker`` in place)."""
    p = tracker.params
    hyps: HypothesisSet = tracker.mhts
    state = tracker.state
    alive = state.alive
    hyps.members &= alive[None, :]
    rows = np.flatnonzero(alive)
    cost, gated = tracker._costs(rows, bev, probability, noise, occupancy, obj_vis)
    cost = np.where(gated, np.inf, cost)
    rd = state.exist[rows] * state.detectability[rows]
    all_missed = -np.log(np.maximum(1.0 - rd * obj_vis[rows], 1e-300))
    row_of_slot = np.full(p.n_objects, -1)
    row_of_slot[rows] = np.arange(len(rows))
    priors = []
    for h in range(len(hyps.cost)):
        member_rows = row_of_slot[hyps.members[h]]
        priors.append((float(hyps.cost[h] + all_missed[member_rows].sum()), member_rows))
    results = mht_k_best(cost, priors, hyps.n_hypotheses)

    # Distinct children: key (slot, detection), slot -1 = new, detection -1 = missed.
    keys: dict[tuple[int, int], int] = {}
    child_members = []
    for _, h, row_to_col in results:
        members = []
        assigned = np.zeros(len(bev), bool)
        for r in priors[h][1]:
            j = int(row_to_col[r])
            if j >= 0:
                assigned[j] = True
            members.append(keys.setdefault((int(rows[r]), j), len(keys)))
        for j in np.flatnonzero(~assigned):
            members.append(keys.setdefault((-1, int(j)), len(keys)))
        child_members.append(members)
    key_array = np.array(list(keys), dtype=np.int64).reshape(-1, 2)
    parent, det = key_array[:, 0], key_array[:, 1]
    membership = np.zeros((len(results), len(keys)), bool)
    for h, members in enumerate(child_members):
        membership[h, members] = True
    costs = np.array([c for c, _, _ in results]) if results else np.zeros(1)

    # Compute every child from its parent.
    mean = tracker.mean[np.maximum(parent, 0)].copy()
    cov = tracker.cov[np.maximum(parent, 0)].copy()
    label = tracker.label[np.maximum(parent, 0)].copy()
    fields = {name: getattr(state, name)[np.maximum(parent, 0)].copy() for name in INTEGRATOR_FIELDS}
    vis = obj_vis[np.maximum(parent, 0)]
    for name, values in fields.items():
        setattr(state, name, values)
    state.capacity = len(keys)
    matched = np.flatnonzero((parent >= 0) & (det >= 0))
    missed = np.flatnonzero((parent >= 0) & (det < 0))
    new = np.flatnonzero(parent < 0)
    if len(matched):
        motion.update(mean, cov, matched, bev[det[matched]], noise[det[matched]], p.flip_tolerance)
        match_weights = state.matched(matched, probability[det[matched]])
    if len(missed):
        state.missed(missed, vis[missed])
    new_exist = state.new_existence(occupancy[det[new]], probability[det[new]])
    if len(new):
        motion.birth(mean, cov, new, bev[det[new]], noise[det[new]], p.new_speed_variance, p.new_turn_variance)
        state.born(new, new_exist, probability[det[new]])
        label[new] = np.arange(tracker.next_label, tracker.next_label + len(new))
        tracker.next_label += len(new)

    # Prune children to the slot capacity by weight × hypothesis support (SPEC §1.9).
    support = np.exp(-(costs - costs.min())) @ membership
    weight = np.zeros(len(keys))
    if len(matched):
        weight[matched] = match_weights
    weight[missed] = state.reported_score[missed]
    weight[new] = new_exist * probability[det[new]]
    weight = weight * support * (state.exist > 0)
    keep = np.sort(np.argsort(-weight, kind="stable")[: p.n_objects])
    keep = keep[weight[keep] > 0]

    # Write the children back into fixed-capacity slots.
    k = p.n_objects
    tracker.mean = np.zeros((k, 7))
    tracker.cov = np.tile(np.eye(7), (k, 1, 1))
    tracker.mean[: len(keep)] = mean[keep]
    tracker.cov[: len(keep)] = cov[keep]
    tracker.label = np.zeros(k, np.int64)
    tracker.label[: len(keep)] = label[keep]
    for name in INTEGRATOR_FIELDS:
        values = np.zeros(k) if name == "exist" else np.ones(k)
        values[: len(keep)] = getattr(state, name)[keep]
        setattr(state, name, values)
    state.capacity = k
    members = np.zeros((len(costs), k), bool)
    members[:, : len(keep)] = membership[:, keep]
    # Merge hypotheses with identical membership (keep the cheapest).
    order = np.argsort(costs, kind="stable")
    _, first = np.unique(members[order], axis=0, return_index=True)
    chosen = np.sort(order[first])
    hyps.cost = costs[chosen] - costs[chosen].min()
    hyps.members = members[chosen]


def reported_slots(tracker) -> NDArray:
    """Slots of the best hypothesis whose existence·genuity passes the report cutoff."""
    best = tracker.mhts.members[tracker.mhts.best]
    return np.flatnonzero(best & tracker.state.alive & (tracker.state.reported_score > tracker.params.report_cutoff))
