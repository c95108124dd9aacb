"""The PDFMHT tracker loop (SPEC §1.8): ego motion, prediction, occupancy, association, updates, report.

Per frame, in the authors' order:

1. move every object into the current ego frame (means *and* covariances) and predict it
   (motion model, survival, region of interest, genuity, detectability); objects whose position
   is more uncertain than 8 m are recycled into the occupancy grid;
2. occupancy grid: re-orient (after 1.2 m of travel), mix, add the entry term, clear the host tile;
3. tile visibility (``visibility=constant`` on the check tiles, the authors'; ``tracks``: line-of-sight
   shadows of the tracked objects on flat ground; ``lidar``: the authors' occlusion map from the sweep)
   and each object's visibility;
4. drop detections outside the check tiles; tag each with its tile's (predicted) occupancy;
5. negative information: occupancy ← occupancy·(1 − visibility); add recycled mass;
6. association (single hypothesis: Hungarian on the cost of SPEC §1.7; or MHT with Murty's k-best,
   ``hypotheses > 1``), then matched / missed / new updates and pruning to ``n_objects``;
7. report objects with existence·genuity > 0.1 with labels that are created when an object is
   first reported, and (optionally) their 1-second-ahead prediction; the reported score is
   existence·genuity, or with ``report_score=localised`` that times the probability that the
   estimate is within the evaluation's match distance (:mod:`.localisation`, issue 15).

Differences from the authors' code, each deliberate (SPEC §7.10):

* the occupancy grid is reset at every new sequence (the authors' grid carried over between
  scenes, so scene *n* started with scene *n − 1*'s untracked-vehicle map);
* ego motion rotates covariances and respects the IMU-camera lever arm (see :mod:`.motion`);
* "w/o genuity" scales new-object existence by the detection score, not by the heading;
* without lidar, tile visibility is the authors' constant by default. Our ``visibility=tracks``
  (shadows of the tracked boxes) was the default until issue 15 measured it against the authors'
  code on the same detections: it excuses PointRCNN's sporadic false boxes behind tracked cars and
  cost 0.65 MOTA on scenes 10-20 (2 points w/o genuity at cutoff 0); docs/pdfmht_vs_authors.md D1;
* "w/o genuity" ignores detections with probability ≤ 0.15 (``no_genuity_min_probability``): the
  authors' PointRCNN reader notes that the no-genuity tracker works better with that cutoff than
  with 0.03. Without genuity every matched object gets score 1, so low-probability false
  detections become confident tracks; with the 0.03 cutoff our "w/o genuity" MOTA is 68.0, with
  0.15 it is 81.4 (paper: 81.4). Set it to 0 to see the former.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from numba import njit
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from framework.api import (
    Boxes,
    ConfigError,
    Detections,
    FrameInputs,
    InputError,
    SequenceInfo,
    Tracker,
    TrackEstimates,
    record_input,
)
from framework.geometry.grid import GridSpec, check_tiles
from plugins.trackers.pdfmht import mht, motion
from plugins.trackers.pdfmht.integrator import Integrator
from plugins.trackers.pdfmht.localisation import match_probability
from plugins.trackers.pdfmht.mht import HypothesisSet
from plugins.trackers.pdfmht.multisensor import LASER_PREFIX
from plugins.trackers.pdfmht.occupancy import OccupancyGrid, OccupancyParams
from plugins.trackers.pdfmht.params import PDFMHTParams
from plugins.trackers.pdfmht.subgrid import gaussian_to_subgrid, object_visibility
from plugins.trackers.pdfmht.visibility import constant_visibility, track_visibility

VISIBILITY_MODES = ("tracks", "constant", "lidar")


@dataclass(frozen=True)
class FrameView:
    """What :meth:`PDFMHT.predict_and_view` learnt about this frame before any detection is used.

    ``live`` are the live slots, ``recycle`` the slots too uncertain to keep, ``tile_visibility``
    the (masked) tile visibility, ``centre``/``probs`` each live object's position over the tiles
    and ``object_visibility`` the ``(n_objects,)`` probability each object is in view.
    """

    live: NDArray
    recycle: NDArray
    tile_visibility: NDArray
    centre: NDArray
    probs: NDArray
    object_visibility: NDArray


def _stack(detections: Sequence[Detections]) -> tuple[NDArray, NDArray, NDArray]:
    """Boxes, probabilities and noise of all batches of a frame (the single-batch case copies nothing)."""
    parts = [d for d in detections if len(d)]
    if len(parts) == 1:
        return parts[0].boxes.bev, parts[0].probability, parts[0].covariance
    if not parts:
        return np.zeros((0, 5)), np.zeros(0), np.zeros((0, 5, 5))
    return (np.concatenate([d.boxes.bev for d in parts]), np.concatenate([d.probability for d in parts]),
            np.concatenate([d.covariance for d in parts]))


@njit(cache=True)
def _in_check_tiles(bev: NDArray, check: NDArray, x0: float, y0: float, tile: float) -> NDArray:
    """Detections whose centre lies in a check tile (the detector's mask, SPEC §1.8 step 7)."""
    out = np.zeros(bev.shape[0], np.bool_)
    for j in range(bev.shape[0]):
        i = int(math.floor((bev[j, 0] - x0) / tile))
        k = int(math.floor((bev[j, 1] - y0) / tile))
        if 0 <= i < check.shape[0] and 0 <= k < check.shape[1]:
            out[j] = check[i, k]
    return out


#: The keys a persistence fit (``mode=persistence`` → ``fitted.yaml``) may set in PDFMHT.
CALIBRATED_KEYS = ("detectability_steady_state", "detectability_timestep_ratio", "false_survival")


def apply_calibration(params: PDFMHTParams, path: str | Path) -> PDFMHTParams:
    """``params`` with the fitted detectability chain and false-object survival of ``path`` (issue 8).

    The file is ``results/persistence/<detector>/fitted.yaml``; its ``source`` block (what it was
    fitted on) is informational. Any other key, or a value that is not a number in (0, 1] (a boolean,
    a string, NaN, inf), is refused in one line naming the file, the key and its line.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "calibration file not found (make one with: python run.py mode=persistence "
                               "detector=<name> dataset.scenes=train)")
    try:
        text = path.read_text()
        record_input(path, text)  # the run's input ledger: a refitted file is a new cache key
        values = yaml.safe_load(text) or {}
    except yaml.YAMLError as error:
        line = getattr(getattr(error, "problem_mark", None), "line", None)
        raise InputError(path, "a YAML mapping of fitted PDFMHT parameters",
                         None if line is None else line + 1) from None
    if not isinstance(values, dict):
        raise InputError(path, f"a YAML mapping with keys {', '.join(CALIBRATED_KEYS)}")
    unknown = sorted(set(values) - set(CALIBRATED_KEYS) - {"source"})
    if unknown:
        raise InputError(path, f"only {', '.join(CALIBRATED_KEYS)} (and source) may be calibrated; got {unknown}")
    fitted = {}
    for key in CALIBRATED_KEYS:
        if key in values:
            value = values[key]
            # bool is an int to Python and YAML reads "true" as one (it became 1.0); NaN fails 0 < value
            if isinstance(value, bool) or not isinstance(value, int | float) or not 0 < value <= 1:
                kind = {bool: " (a boolean)", str: " (a string)", type(None): " (empty)"}.get(type(value), "")
                line = None
                try:  # the key's line, for the message
                    node = yaml.compose(path.read_text())
                    line = next((k.start_mark.line + 1 for k, _ in node.value if getattr(k, "value", None) == key),
                                None) if isinstance(node, yaml.MappingNode) else None
                except yaml.YAMLError:
                    pass
                raise InputError(path, f"{key} must be a number in (0, 1], got {value!r}{kind}", line)
            fitted[key] = float(value)
    return dataclasses.replace(params, **fitted)


class PDFMHT(Tracker):
    """Persistent Detector Failures MHT (Motro & Ghosh 2019)."""

    def __init__(self, params: PDFMHTParams) -> None:
        if params.visibility not in VISIBILITY_MODES:
            raise ConfigError(f"tracker.visibility must be one of {', '.join(VISIBILITY_MODES)}; "
                              f"got {params.visibility!r}")
        if params.hypotheses < 1 or params.n_objects < 1:
            raise ConfigError("tracker.hypotheses and tracker.n_objects must be at least 1")
        if len(params.process_noise) != 7:
            raise ConfigError(f"tracker.process_noise needs 7 values, got {len(params.process_noise)}")
        if params.calibration:
            params = apply_calibration(params, params.calibration)
        if not 0.0 <= params.false_survival <= 1.0:
            raise ConfigError(f"tracker.false_survival must lie in [0, 1], got {params.false_survival}")
        self.params = params
        self.spec = GridSpec()
        self.check = check_tiles(self.spec)
        self.q2dt = np.square(np.asarray(params.process_noise, np.float64)) * params.dt
        self.occupancy = OccupancyGrid(self.spec, OccupancyParams(entry=params.occupancy_entry))
        self.mhts = HypothesisSet(params.hypotheses) if params.hypotheses > 1 else None
        self.fusion = None  # a plugins.trackers.pdfmht.multisensor.FusionState once laser batches arrive
        self.start_sequence(None)

    # ------------------------------------------------------------------ state
    def start_sequence(self, info: SequenceInfo | None) -> None:
        """Forget all objects, labels and the occupancy map."""
        k = self.params.n_objects
        self.mean = np.zeros((k, 7))
        self.cov = np.tile(np.eye(7), (k, 1, 1))
        self.state = Integrator(self.params, k)
        self.label = np.zeros(k, np.int64)
        self.next_label = 1
        self.calibration = None if info is None else info.calibration
        self._tile_visibility = constant_visibility(self.spec, self.params.constant_visibility)
        self.occupancy.reset()
        if self.mhts is not None:
            self.mhts.reset(k)
        if self.fusion is not None:
            self.fusion.reset()

    # ------------------------------------------------------------------ per frame
    def step(self, inputs: FrameInputs, detections: Sequence[Detections]) -> TrackEstimates:
        """One frame of SPEC §1.8; batches from lidar lasers switch to the fused loop (SPEC §5.3)."""
        if any(d.sensor.startswith(LASER_PREFIX) for d in detections):
            if self.fusion is None:
                from plugins.trackers.pdfmht.multisensor import FusionState  # only fused runs need it

                self.fusion = FusionState(self)
            return self.fusion.step(inputs, detections)
        p = self.params
        bev, probability, noise = _stack(detections)
        if not p.genuity and p.no_genuity_min_probability > 0:
            confident = probability > p.no_genuity_min_probability
            bev, probability, noise = bev[confident], probability[confident], noise[confident]
        view = self.predict_and_view(inputs)
        bev, probability, noise, occupancy = self.tag_detections(inputs, bev, probability, noise)
        self.observe_and_recycle(view, view.tile_visibility)
        if self.mhts is None:
            self._associate_and_update(bev, probability, noise, occupancy, view.object_visibility)
        else:
            mht.associate_and_update(self, bev, probability, noise, occupancy, view.object_visibility)
        return self._report(inputs)

    def predict_and_view(self, inputs: FrameInputs) -> FrameView:
        """Steps 1–3 of SPEC §1.8: ego motion, prediction, occupancy prediction, visibility."""
        p = self.params
        # 1. ego motion and prediction
        alive = self.state.alive
        motion.reorient(self.mean, self.cov, alive, inputs.ego_from_previous)
        motion.predict(self.mean, self.cov, alive, p.dt, self.q2dt, p.turn_damping_variance)
        self.state.predict(self.mean[:, 0], self.mean[:, 1], self.mean[:, 5])
        motion.kill_invalid(self.mean, self.cov, self.state.exist)
        alive = self.state.alive
        recycle = alive & (motion.position_spread(self.cov) > p.recycle_std)

        # 2. occupancy prediction
        self.occupancy.reorient(inputs.ego_from_previous)
        self.occupancy.predict()

        # 3. visibility
        if p.visibility == "constant":
            tile_vis = constant_visibility(self.spec, p.constant_visibility)
        elif p.visibility == "lidar":
            if inputs.lidar is None or self.calibration is None:
                raise ConfigError("tracker.visibility=lidar needs lidar sweeps: set dataset.lidar=real or "
                                  "dataset.lidar=simulated")
            from framework.lidar.occlusion import lidar_visibility  # numba-heavy: load on demand

            tile_vis, _ = lidar_visibility(self.spec, inputs.lidar, self.calibration)
        else:
            occluders = alive & ~recycle & (self.state.exist > 0.01)  # fainter shadows change nothing visible
            if self.mhts is not None:
                occluders &= self.mhts.members[self.mhts.best]
            live = np.flatnonzero(occluders)
            tile_vis = track_visibility(self.spec, self.mean[live, :5], self.state.exist[live],
                                        p.constant_visibility, p.min_visibility)
        self._tile_visibility = tile_vis
        if inputs.tile_mask is not None:  # undetected tiles give no negative information (SPEC §6)
            tile_vis = tile_vis * inputs.tile_mask
        live = np.flatnonzero(alive)
        centre, probs = gaussian_to_subgrid(self.mean[live, :2], self.cov[live, :2, :2], self.spec)
        return FrameView(live, recycle, tile_vis, centre, probs, self.object_visibility(live, centre, probs, tile_vis))

    def object_visibility(self, live: NDArray, centre: NDArray, probs: NDArray, tile_vis: NDArray) -> NDArray:
        """``(n_objects,)`` probability that each live object is in view under tile visibility ``tile_vis``."""
        obj_vis = np.zeros(self.params.n_objects)
        obj_vis[live] = object_visibility(centre, probs, tile_vis)
        return obj_vis

    def tag_detections(self, inputs: FrameInputs, bev: NDArray, probability: NDArray, noise: NDArray
                       ) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        """Step 4: keep detections in the (masked) check tiles, tagged with their tile's predicted occupancy."""
        tiles = self.check if inputs.tile_mask is None else self.check & inputs.tile_mask
        keep = _in_check_tiles(bev, tiles, self.spec.x0, self.spec.y0, self.spec.tile)
        if not keep.all():
            bev, probability, noise = bev[keep], probability[keep], noise[keep]
        return bev, probability, noise, self.occupancy.occupancy_at(bev[:, :2])

    def observe_and_recycle(self, view: FrameView, tile_vis: NDArray) -> None:
        """Step 5: negative information o ← o·(1 − v), then recycled objects' mass back into the grid."""
        self.occupancy.observe(tile_vis)
        recycle = view.recycle
        if recycle.any():
            r_idx = np.flatnonzero(recycle[view.live])
            self.occupancy.add_mass(view.centre[r_idx], view.probs[r_idx], self.state.exist[view.live[r_idx]])
            self.state.kill(np.flatnonzero(recycle))

    # ------------------------------------------------------------------ association
    def _costs(self, rows: NDArray, bev: NDArray, probability: NDArray, noise: NDArray, occupancy: NDArray,
               obj_vis: NDArray, range_bias: NDArray | None = None) -> tuple[NDArray, NDArray]:
        """Association cost of SPEC §1.7 (relative to "missed" and "new or false"), and gated pairs.

        ``range_bias (n_objects,)``: the camera's multiplicative range bias per object (fusion,
        SPEC §5.1): the object is compared with a detection as if it stood at b·(x, y).
        """
        p = self.params
        mean, cov = self.mean, self.cov
        if range_bias is not None:
            mean, cov = motion.scale_position(mean, cov, range_bias)
        nll = motion.nll_matrix(mean, cov, rows, bev, noise, p.gate_sigma ** 2, p.flip_tolerance, p.flip_cost)
        miss = self.state.miss_odds(rows, obj_vis[rows])
        q = p.exist_object_ratio
        new_mass = q * occupancy * (1.0 if p.genuity else probability) + (1.0 - q)
        nll_new = motion.peak_nll_of_doubled_noise(noise)
        new = np.log(new_mass) - nll_new + p.match_nll_offset
        gated = nll >= motion.GATED
        cost = nll + miss[:, None] + new[None, :]
        cost[gated] = motion.GATED
        return cost, gated

    def _associate_and_update(self, bev: NDArray, probability: NDArray, noise: NDArray, occupancy: NDArray,
                              obj_vis: NDArray, range_bias: NDArray | None = None) -> tuple[NDArray, NDArray]:
        """Single-hypothesis association and every update of one batch; returns (matched slots, their columns).

        With ``range_bias`` (fusion), a matched detection updates its object as the debiased
        measurement z/b with noise R/b² (the same likelihood as comparing b·x with z).
        """
        p = self.params
        rows = np.flatnonzero(self.state.alive)
        cost, _ = self._costs(rows, bev, probability, noise, occupancy, obj_vis, range_bias)
        pair_rows, pair_cols = self._single_hypothesis(cost)
        matched_slots = rows[pair_rows]
        is_missed = np.ones(len(rows), bool)
        is_missed[pair_rows] = False
        missed_slots = rows[is_missed]
        is_new = np.ones(len(bev), bool)
        is_new[pair_cols] = False
        new_cols = np.flatnonzero(is_new)

        # Matched and missed updates (existing slots, in place).
        if len(matched_slots):
            z, r = bev[pair_cols], noise[pair_cols]
            if range_bias is not None:
                z, r = motion.unscale_measurement(z, r, range_bias[matched_slots])
            motion.update(self.mean, self.cov, matched_slots, z, r, p.flip_tolerance)
            match_weights = self.state.matched(matched_slots, probability[pair_cols])
        if len(missed_slots):
            self.state.missed(missed_slots, obj_vis[missed_slots])

        # New objects from unmatched detections, then pruning to the slot capacity.
        new_exist = self.state.new_existence(occupancy[new_cols], probability[new_cols])
        weights_new = new_exist * probability[new_cols]
        free = np.flatnonzero(~self.state.alive)
        if len(new_cols) > len(free):
            weights_old = np.zeros(p.n_objects)
            if len(matched_slots):
                weights_old[matched_slots] = match_weights
            weights_old[missed_slots] = self.state.reported_score[missed_slots]
            alive = np.flatnonzero(self.state.alive)
            everything = np.concatenate([weights_old[alive], weights_new])
            keep = np.argsort(-everything, kind="stable")[: p.n_objects]
            keep_old = np.zeros(len(alive), bool)
            keep_old[keep[keep < len(alive)]] = True
            self.state.kill(alive[~keep_old])
            kept_new = np.sort(keep[keep >= len(alive)] - len(alive))
            new_cols, new_exist = new_cols[kept_new], new_exist[kept_new]
            free = np.flatnonzero(~self.state.alive)
        slots = free[: len(new_cols)]
        if len(slots):
            self._birth(slots, bev[new_cols], noise[new_cols], new_exist, probability[new_cols])
        return matched_slots, pair_cols

    def _single_hypothesis(self, cost: NDArray) -> tuple[NDArray, NDArray]:
        """Hungarian on the cost clipped at 0; keep pairs with negative cost (SPEC §1.7)."""
        if cost.size == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        rows, cols = linear_sum_assignment(np.minimum(cost, 0.0))
        good = cost[rows, cols] < 0
        return rows[good], cols[good]

    def _birth(self, slots: NDArray, bev: NDArray, noise: NDArray, existence: NDArray, probability: NDArray) -> None:
        p = self.params
        motion.birth(self.mean, self.cov, slots, bev, noise, p.new_speed_variance, p.new_turn_variance)
        self.label[slots] = 0
        self.state.born(slots, existence, probability)
        self.state.kill(slots[existence <= 0])
        if self.fusion is not None:
            self.fusion.born(slots)

    # ------------------------------------------------------------------ track-before-detect
    def detection_priorities(self) -> NDArray:
        """How much detecting each tile is worth next frame (SPEC §6), times its visibility.

        Score = occupancy + Σ_objects tile_prob · U, with
        U = r·(0.05/0.9)·clip(√(Var x + Var y), 0, 3) + (1 − r)·r·(0.4·3/0.9): uncertain existence
        and uncertain position attract detection. Computed after this frame's update and used for
        the next frame's tile choice (one frame of latency; the authors computed it after the next
        prediction).
        """
        alive = np.flatnonzero(self.state.exist > 1e-3)
        score = self.occupancy.values.copy()
        if len(alive):
            r = self.state.exist[alive]
            spread = np.sqrt(self.cov[alive, 0, 0] + self.cov[alive, 1, 1])
            value = r * (0.05 / 0.9) * np.clip(spread, 0.0, 3.0) + (1.0 - r) * r * (0.4 * 3 / 0.9)
            centre, probs = gaussian_to_subgrid(self.mean[alive, :2], self.cov[alive, :2, :2], self.spec)
            grid = OccupancyGrid(self.spec, OccupancyParams(initial=0.0))
            grid.add_mass(centre, probs, value)
            score += grid.values
        return score * self._tile_visibility

    # ------------------------------------------------------------------ output
    def _report(self, inputs: FrameInputs) -> TrackEstimates:
        p = self.params
        score = self.state.reported_score
        if self.mhts is None:
            reported = np.flatnonzero(self.state.alive & (score > p.report_cutoff))
        else:
            reported = mht.reported_slots(self)
        unlabelled = reported[self.label[reported] == 0]
        self.label[unlabelled] = np.arange(self.next_label, self.next_label + len(unlabelled))
        self.next_label += len(unlabelled)
        boxes = Boxes(self.mean[reported, :5])
        score = score[reported]
        if p.report_score == "localised":  # × P(within match distance), issue 15; the reported set is unchanged
            score = score * match_probability(self.mean[reported, 2], self.cov[reported, :2, :2],
                                              p.report_match_along, p.report_match_across)
        elif p.report_score != "existence":
            raise ConfigError(f"tracker.report_score must be existence or localised; got {p.report_score!r}")
        predicted = {}
        horizon = inputs.horizon  # eval.prediction_frames: the horizon is set in one place
        if horizon > 0 and len(inputs.future_ego) >= horizon:
            predicted[horizon] = self._predict_ahead(reported, inputs.future_ego[:horizon])
        return TrackEstimates(inputs.frame, self.label[reported], boxes, score, predicted)

    def _predict_ahead(self, slots: NDArray, future_ego: NDArray) -> Boxes:
        """Each object's box ``len(future_ego)`` frames ahead, in that frame (SPEC §1.8 prediction mode)."""
        p = self.params
        mean = self.mean[slots].copy()
        cov = self.cov[slots].copy()
        scale = math.sqrt(p.prediction_heading_variance_scale)
        cov[:, 2, :] *= scale
        cov[:, :, 2] *= scale
        motion.predict_ahead(mean, cov, np.ascontiguousarray(future_ego), p.dt, self.q2dt, p.turn_damping_variance)
        mean[:, 3:5] = np.abs(mean[:, 3:5])
        return Boxes(mean[:, :5])
