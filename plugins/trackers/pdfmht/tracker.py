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

Composition (issue 16): every object lives in one state record (:class:`.slots.Slots`, numpy arrays over
slots); the integrator rules (:mod:`.integrator`), the association (:mod:`.association`: single hypothesis,
or :mod:`.mht`: Murty MHT) and the per-batch updates (:mod:`.camera`, and the lasers of :mod:`.multisensor`)
are roles that act on it, and :meth:`PDFMHT.step` predicts once and then loops over (update, batch) pairs.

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
from pathlib import Path

import numpy as np
import yaml
from numpy.typing import NDArray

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
from framework.tracking.common import stack_detections
from plugins.trackers.image_boxes import stacked_bbox2d
from plugins.trackers.pdfmht import frame_kernels, heights, motion
from plugins.trackers.pdfmht.association import Association, SingleHypothesis
from plugins.trackers.pdfmht.camera import CameraBatch, CameraUpdate, FrameView, SensorUpdate
from plugins.trackers.pdfmht.integrator import Integrator
from plugins.trackers.pdfmht.localisation import COS, NODES
from plugins.trackers.pdfmht.mht import MurtyMHT
from plugins.trackers.pdfmht.multisensor import Fusion, split_batches
from plugins.trackers.pdfmht.occupancy import OccupancyGrid, OccupancyParams
from plugins.trackers.pdfmht.params import PDFMHTParams
from plugins.trackers.pdfmht.slots import Slots
from plugins.trackers.pdfmht.subgrid import SUBGRID, gaussian_to_subgrid
from plugins.trackers.pdfmht.visibility import constant_visibility, track_visibility

VISIBILITY_MODES = ("tracks", "constant", "lidar")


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
    """Persistent Detector Failures MHT (Motro & Ghosh 2019), composed of roles sharing one state record.

    ``slots`` (:class:`.slots.Slots`) holds every object; ``rules`` (:class:`.integrator.Integrator`) are
    the existence, genuity and detectability updates; ``association`` is single-hypothesis or Murty MHT;
    ``camera`` and (with laser batches) ``fusion.laser`` are the per-batch updates that :meth:`step` loops over.
    """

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
        self._grid_origin = (float(self.spec.x0), float(self.spec.y0), float(self.spec.tile))
        self._heading_scale = math.sqrt(params.prediction_heading_variance_scale)
        self.q2dt = np.square(np.asarray(params.process_noise, np.float64)) * params.dt
        self.occupancy = OccupancyGrid(self.spec, OccupancyParams(entry=params.occupancy_entry))
        self.slots = Slots(params.n_objects)
        self.rules = Integrator(params)
        kind = MurtyMHT if params.hypotheses > 1 else SingleHypothesis
        self.association: Association = kind(params, self.rules, self.slots)
        self.camera = CameraUpdate(params, self.spec, self.check, self.occupancy, self.slots, self.association)
        self.fusion: Fusion | None = None  # made when the first laser batch arrives
        self.start_sequence(None)

    # ------------------------------------------------------------------ state
    def start_sequence(self, info: SequenceInfo | None) -> None:
        """Forget all objects, labels and the occupancy map."""
        self.slots.reset()
        self.calibration = None if info is None else info.calibration
        self._constant_visibility = constant_visibility(self.spec, self.params.constant_visibility)
        self._constant_visibility.flags.writeable = False  # returned every frame with visibility=constant
        self._tile_visibility = self._constant_visibility
        self.occupancy.reset()
        self.association.reset(self.params.n_objects)
        if self.fusion is not None:
            self.fusion.reset()

    # ------------------------------------------------------------------ per frame
    def step(self, inputs: FrameInputs, detections: Sequence[Detections]) -> TrackEstimates:
        """One frame of SPEC §1.8: predict, then one update per batch (camera, then each laser, SPEC §5.3)."""
        cameras, lasers = split_batches(detections)
        camera = stack_detections(cameras)
        bev, probability, noise = camera.boxes.bev, camera.probability, camera.covariance
        outline = heights.detection_outline(camera.boxes, stacked_bbox2d(cameras))  # carried, not filtered
        p = self.params
        if not p.genuity and p.no_genuity_min_probability > 0:  # module docstring: the no-genuity cut
            confident = probability > p.no_genuity_min_probability
            bev, probability, noise = bev[confident], probability[confident], noise[confident]
            outline = None if outline is None else outline[confident]
        updates: list[tuple[SensorUpdate, object]] = [(self.camera, CameraBatch(bev, probability, noise, outline))]
        if lasers:
            if self.fusion is None:
                self.fusion = Fusion(self.params, self.spec, self.check, self.slots, self.rules)
            updates += [(self.fusion.laser, batch) for batch in lasers]
        view = self.predict_and_view(inputs)
        if lasers:
            self.fusion.start_frame(inputs)
        self.camera.range_bias = self.slots.bias if lasers else None
        for update, batch in updates:
            update.update(inputs, view, batch)
        if lasers:
            self.fusion.end_frame(self.camera.matched, self.camera.matched_range)
        return self.report(inputs)

    def predict_and_view(self, inputs: FrameInputs) -> FrameView:
        """Steps 1–3 of SPEC §1.8: ego motion, prediction, occupancy prediction, visibility."""
        p, s = self.params, self.slots
        # 1. ego motion and prediction (motion, integrator rules, invalid and too uncertain objects: one kernel)
        ego = np.ascontiguousarray(inputs.ego_from_previous, np.float64)
        live, recycle = frame_kernels.predict_frame(s.mean, s.cov, s.exist, s.genuity, s.detectability, s.score_rms,
                                                    s.stationary, ego, p.dt, self.q2dt, p.turn_damping_variance,
                                                    p.recycle_std, *self.rules.predict_constants)

        # 2. occupancy prediction
        self.occupancy.advance(ego)

        # 3. visibility
        tile_vis = self.tile_visibility(inputs, live, recycle)
        self._tile_visibility = tile_vis
        if inputs.tile_mask is not None:  # undetected tiles give no negative information (SPEC §6)
            tile_vis = tile_vis * inputs.tile_mask
        n = len(live)
        centre, probs, obj_vis = np.empty((n, 2), np.int64), np.empty((n, SUBGRID, SUBGRID)), np.empty(s.capacity)
        frame_kernels.view_kernel(s.mean, s.cov, live, *self._grid_origin, tile_vis, centre, probs, obj_vis)
        return FrameView(live, recycle, tile_vis, centre, probs, obj_vis)

    def tile_visibility(self, inputs: FrameInputs, live: NDArray, recycle: NDArray) -> NDArray:
        """Step 3: the tile visibility of ``tracker.visibility``; the ``live`` slots not to ``recycle`` may cast
        shadows."""
        p, s = self.params, self.slots
        if p.visibility == "constant":
            return self._constant_visibility
        if p.visibility == "lidar":
            if inputs.lidar is None or self.calibration is None:
                raise ConfigError("tracker.visibility=lidar needs lidar sweeps: set dataset.lidar=real or "
                                  "dataset.lidar=simulated")
            from framework.lidar.occlusion import lidar_visibility  # numba-heavy: load on demand

            return lidar_visibility(self.spec, inputs.lidar, self.calibration)[0]
        kept = s.alive & ~recycle
        occluders = self.association.occluders(kept & (s.exist > 0.01))  # fainter shadows change nothing visible
        shadows = np.flatnonzero(occluders)
        return track_visibility(self.spec, s.mean[shadows, :5], s.exist[shadows], p.constant_visibility,
                                p.min_visibility)

    # ------------------------------------------------------------------ track-before-detect
    def detection_priorities(self) -> NDArray:
        """How much detecting each tile is worth next frame (SPEC §6), times its visibility.

        Score = occupancy + Σ_objects tile_prob · U, with
        U = r·(0.05/0.9)·clip(√(Var x + Var y), 0, 3) + (1 − r)·r·(0.4·3/0.9): uncertain existence
        and uncertain position attract detection. Computed after this frame's update and used for
        the next frame's tile choice (one frame of latency; the authors computed it after the next
        prediction).
        """
        s = self.slots
        alive = np.flatnonzero(s.exist > 1e-3)
        score = self.occupancy.values.copy()
        if len(alive):
            r = s.exist[alive]
            spread = np.sqrt(s.cov[alive, 0, 0] + s.cov[alive, 1, 1])
            value = r * (0.05 / 0.9) * np.clip(spread, 0.0, 3.0) + (1.0 - r) * r * (0.4 * 3 / 0.9)
            centre, probs = gaussian_to_subgrid(s.mean[alive, :2], s.cov[alive, :2, :2], self.spec)
            grid = OccupancyGrid(self.spec, OccupancyParams(initial=0.0))
            grid.add_mass(centre, probs, value)
            score += grid.values
        return score * self._tile_visibility

    # ------------------------------------------------------------------ output
    def report(self, inputs: FrameInputs) -> TrackEstimates:
        """Step 7: objects above the report cutoff, labelled when first reported, and their predictions.

        The records are built with ``trusted`` (no copy, no check): every array is made here, and the
        runner checks the estimates once at the plugin boundary.
        """
        p, s = self.params, self.slots
        localised = p.report_score == "localised"  # × P(within match distance), issue 15; same reported set
        if not localised and p.report_score != "existence":
            raise ConfigError(f"tracker.report_score must be existence or localised; got {p.report_score!r}")
        reported = self.association.reported(p.report_cutoff)
        n = len(reported)
        ids, bev, score = np.empty(n, np.int64), np.empty((n, 5)), np.empty(n)
        exponents = np.empty((n if localised else 0, NODES))
        s.next_label = frame_kernels.report_kernel(s.label, s.mean, s.cov, s.exist, s.genuity, reported, s.next_label,
                                                   ids, bev, score, exponents, p.report_match_along,
                                                   p.report_match_across, COS)
        horizon = inputs.horizon  # eval.prediction_frames: the horizon is set in one place
        ahead = horizon > 0 and len(inputs.future_ego) >= horizon
        if n and (localised or ahead):
            boxes_ahead = np.empty((n if ahead else 0, 5))
            # numpy's expm1, not numba's: they differ in the last bit for some arguments (localisation module)
            frame_kernels.finish_report(np.expm1(exponents), score, s.mean, s.cov, reported,
                                        inputs.future_ego[:horizon], self._heading_scale, p.dt, self.q2dt,
                                        p.turn_damping_variance, boxes_ahead)
        else:
            boxes_ahead = np.empty((0, 5))
        # Heights and image boxes carried from the associated detections (:mod:`.heights`); predictions keep
        # the current heights (KITTI's ground is flat to centimetres over a second).
        z, half_height, bbox2d = heights.reported_outline(s.outline, reported)
        predicted = {horizon: Boxes.trusted(boxes_ahead, z, half_height)} if ahead else {}
        return TrackEstimates.trusted(inputs.frame, ids, Boxes.trusted(bev, z, half_height), score, predicted, bbox2d)

    def predict_ahead(self, slots: NDArray, future_ego: NDArray) -> Boxes:
        """Each object's box ``len(future_ego)`` frames ahead, in that frame (SPEC §1.8 prediction mode)."""
        p = self.params
        return Boxes.trusted(motion.predict_rows_ahead(self.slots.mean, self.slots.cov, slots,
                                                       np.ascontiguousarray(future_ego), self._heading_scale, p.dt,
                                                       self.q2dt, p.turn_damping_variance))
