"""Tracker ``ab3dmot``: a faithful reimplementation of AB3DMOT (Weng et al.), the paper's baseline.

Why it is here: Motro & Ghosh compare PDFMHT against AB3DMOT run on the same PointRCNN
detections. To reproduce that comparison, and to see how much of it depends on which AB3DMOT was
run, both versions are available as presets (SPEC §3):

* ``preset="2019"`` (default): the July–Aug 2019 code the paper compared against (SPEC §3.1):
  3-D IoU, Hungarian, threshold 0.1, min_hits 3, max_age 2, no ego-motion compensation.
* ``preset="2022"``: the 2022 refactor's Car configuration (SPEC §3.2): generalized 3-D IoU,
  Hungarian, threshold -0.2, min_hits 3, max_age 2, ego-motion compensation of track positions.

Every constant can be overridden individually (:class:`AB3DMOTParams`).

Algorithm (both presets; SPEC §3.1, §3.2)
-----------------------------------------
State per track ``[x, y, z, θ, l, w, h, vx, vy, vz]``: a constant-velocity Kalman filter with
dt = 1 frame, ``H = [I7 0]``, ``R = I7``, ``P0 = diag(10 ×7, 10000 ×3)``,
``Q = diag(1 ×7, 0.01 ×3)``, born at the detection with zero velocity. Per frame:

1. predict every track (``time_since_update += 1``; the hit streak resets if the previous step
   was unmatched); wrap θ;
2. 2022 only: move each predicted position (x, y, z) by the ego motion from the previous frame;
   heading and velocity are deliberately *not* rotated, as in the authors' code;
3. associate detections with predicted tracks on the affinity matrix (3-D IoU, GIoU-3D or minus
   the 3-D centre distance) by Hungarian assignment on ``-affinity`` or by greedy
   first-come-first-served matching; assigned pairs with affinity below the threshold are
   rejected (a distance threshold is negated, since affinity = -distance);
4. update matched tracks after the orientation correction (the track's heading is turned by π
   when it differs from the detection's by more than 90°, then shifted by 2π towards it); wrap θ;
5. start a track at every unmatched detection (``hits = 1``);
6. report every track with ``time_since_update < max_age`` and
   (``hits >= min_hits`` or ``frame_count <= min_hits``); a track missed in this frame is
   reported at its predicted box. Output id = internal id + 1;
7. delete tracks with ``time_since_update >= max_age``.

The filter works on struct-of-arrays state: all means are one ``(K, 10)`` array, all covariances one
``(K, 10, 10)`` array and the counters one ``(K, 4)`` integer table. A frame is two numba calls
(:mod:`.ab3dmot_frame`, built from the kernels of :mod:`.ab3dmot_kernels`) around the assignment; the
gain's linear solve is NumPy's own LAPACK call (:mod:`.numpy_gesv`).

1-second prediction
-------------------
``predicted[predict_frames]`` extrapolates each reported track at constant velocity,
``p + h·v``, in the current frame and then moves it by the *true* future ego motion into frame
``k + h`` (paper footnote 1: the sensing vehicle's motion "is directly accounted for rather than
predicted"); the heading is kept and turned by the future ego yaw.

Without ego compensation (2019) the filter works in the moving ego frame, so its velocity is
relative to the ego car and already contains the ego motion: a parked car seen from a car
driving at 10 m/s has v ≈ -1 m/frame. Adding the true future ego motion on top would count the
ego motion twice. The prediction therefore first removes the ego-induced part: a static world
point now at ``p`` was at ``T⁻¹p`` one frame ago (``T`` = ``inputs.ego_from_previous``), so its
apparent velocity is ``u = p - T⁻¹p`` and ``v - u`` estimates the velocity over the ground. This
uses the latest ego step only, so it is exact for steady ego motion and approximate while the
ego car accelerates or turns harder. With ego compensation (2022) the filter's velocity is
already over the ground and is used as is.

Differences from the authors' code
----------------------------------
* **BEV frame instead of the rectified camera frame.** The authors filter
  ``[x_cam, y_cam, z_cam, ry, l, w, h, ...]`` with ``y_cam`` the box *bottom* (camera y points
  down). Here the state is ``[x_bev, y_bev, z_bottom, θ, l, w, h, ...]`` with
  ``x_bev = z_cam``, ``y_bev = -x_cam``, ``z_bottom = -y_cam`` (bottom height, z up),
  ``θ = 3π/2 - ry`` and **full** sizes l, w, h. The position block and, identically, the velocity
  block are mapped by a signed permutation (an orthogonal matrix); θ is negated and offset.
  Because P0, Q and R are multiples of the identity within the position block and within the
  velocity block and F applies the same map to both, every gain and every estimate is exactly
  the camera-frame one mapped into BEV. Keeping the bottom height and full sizes in the state
  (not the box centre or half sizes) is what keeps this exact: the centre ``z_bottom + h/2``
  would couple z with h, and half sizes would need R = I/4 to match. Boxes are converted to
  centre height and half sizes only for association and output. Headings are wrapped to
  [-π, π) in BEV rather than in camera angles; since the orientation correction works on the
  wrapped difference, it gives the same heading modulo 2π.
* **Score.** The authors output the raw detector score of the last matched detection. The
  evaluator needs scores in (0, 1], so the reported score is its logistic function
  ``1 / (1 + exp(-raw))``, a strictly monotone transform that leaves every threshold-swept curve
  unchanged (:func:`framework.tracking.common.positive_score`).
* **Ids** restart at 1 in every sequence; the 2019 code used one class-level counter for all
  sequences (only per-sequence uniqueness matters to the evaluation).
* **frame_count** counts frames from the first frame handed to the tracker; the 2019 driver
  started each sequence at its first frame with a detection.
* **Orientation correction** is the flip-by-π rule of SPEC §3.1; the very first public commit
  (4009ba5) negated the track heading instead and was superseded in the 2019 code.
* **Hungarian solver**: SciPy's ``linear_sum_assignment`` instead of sklearn's removed
  ``linear_assignment``; both return an optimal assignment and can differ only between exactly
  tied assignments. The 2019 code stored its IoU matrix in float32; here it is float64.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from framework.api import (
    Boxes,
    ConfigError,
    Detections,
    FrameInputs,
    SequenceInfo,
    Tracker,
    TrackerSpec,
    TrackEstimates,
    concatenate_batches,
    hookimpl,
    wrap_angle,
)
from framework.assignment import linear_sum_assignment
from framework.geometry.iou import giou3d_matrix, iou3d_matrix
from plugins.trackers.ab3dmot_frame import centre_affinity, frame_finish, frame_start
from plugins.trackers.ab3dmot_settings import PRESETS, AB3DMOTParams, AB3DMOTSettings
from plugins.trackers.image_boxes import BoxesById, stacked_bbox2d

__all__ = ["AB3DMOT", "PRESETS", "AB3DMOTParams", "AB3DMOTSettings", "greedy_assignment", "orientation_correction",
           "persistbench_trackers"]

_DIM_X = 10
_NO_PAIRS = np.zeros(0, np.int64)
_NO_AFFINITY = np.zeros((0, 0))
_NO_DETECTIONS = (np.zeros((0, 5)), np.zeros(0), np.zeros(0), np.zeros(0))
_START_CAPACITY = 64                                    # tracks and detections; the buffers grow as needed


def orientation_correction(track_theta: NDArray, det_theta: NDArray) -> NDArray:
    """Track headings made to agree with the detections' before the update (SPEC §3.1).

    A detector often reports a car facing backwards; averaging headings π apart would make the box
    spin. Both angles are wrapped; when they differ by more than 90° (and less than 270°) the
    track is turned by π and re-wrapped; when they still differ by 270° or more (they straddle
    ±π) the track is shifted by 2π towards the detection. The result lies within 90° of the
    detection, possibly outside [-π, π) until the update re-wraps it.
    """
    trk = wrap_angle(track_theta)
    det = wrap_angle(det_theta)
    diff = np.abs(det - trk)
    flip = (diff > np.pi / 2) & (diff < 1.5 * np.pi)
    trk = np.where(flip, wrap_angle(trk + np.pi), trk)
    straddle = np.abs(det - trk) >= 1.5 * np.pi
    return np.where(straddle, trk + np.where(det > trk, 2 * np.pi, -2 * np.pi), trk)


def greedy_assignment(affinity: NDArray, threshold: float) -> tuple[NDArray, NDArray]:
    """Greedy matching: all pairs by affinity descending, each taken unless a side is taken.

    AB3DMOT 2022 matches first and rejects pairs below the threshold afterwards; since pairs come in
    descending order, stopping at the first pair below the threshold gives the same matches.
    """
    n, m = affinity.shape
    order = np.argsort(-affinity, axis=None, kind="stable")
    row_used = np.zeros(n, bool)
    col_used = np.zeros(m, bool)
    rows: list[int] = []
    cols: list[int] = []
    limit = min(n, m)
    for flat in order:
        r, c = divmod(int(flat), m)
        if affinity[r, c] < threshold or len(rows) == limit:
            break
        if not row_used[r] and not col_used[c]:
            row_used[r] = col_used[c] = True
            rows.append(r)
            cols.append(c)
    return np.array(rows, dtype=np.int64), np.array(cols, dtype=np.int64)


class AB3DMOT(Tracker):
    """AB3DMOT, 2019 or 2022 (see the module docstring for the algorithm and its provenance).

    Parameters
    ----------
    params
        The config; :meth:`AB3DMOTParams.resolve` gives the constants in use (:attr:`settings`).
    """

    def __init__(self, params: AB3DMOTParams) -> None:
        self.settings = params.resolve()
        self._overlap = {"iou_3d": iou3d_matrix, "giou_3d": giou3d_matrix}.get(self.settings.metric)  # None: dist_3d
        self._threshold = self.settings.affinity_threshold
        self._motion = np.eye(4)                    # frame_start's motion into frame k + horizon
        self._x, self._P = np.zeros((0, _DIM_X)), np.zeros((0, _DIM_X, _DIM_X))
        self._counts, self._raw, self._z = np.zeros((0, 4), np.int64), np.zeros(0), np.zeros((0, 7))
        self._image_boxes = BoxesById()             # the last matched detection's 2-D box, by internal id
        self.start_sequence(None)
        self._reserve(_START_CAPACITY, _START_CAPACITY)

    def start_sequence(self, info: SequenceInfo | None) -> None:
        """Forget every track; ids restart at 1 and ``frame_count`` at 0."""
        self._n = 0                                 # tracks: the first _n rows of the state buffers
        self._next_id = 0
        self._frame_count = 0
        self._image_boxes.reset()
        self._kept_boxes = False

    def _reserve(self, tracks: int, detections: int) -> None:
        """Room for ``tracks`` tracks in the state buffers and ``detections`` measurement rows (tracks kept).

        The state lives in buffers updated in place, so that a frame allocates and returns no state:
        means ``_x`` ``[x, y, z_bottom, θ, l, w, h, vx, vy, vz]``, covariances ``_P``, per track
        ``_counts`` (columns: internal id = output id - 1, all hits with the birth detection, consecutive
        hits, kept for fidelity but unused for output, time_since_update) and ``_raw``, the raw score of
        the last matched detection.
        """
        if tracks > len(self._x):
            capacity, n = max(tracks, 2 * len(self._x)), self._n
            state = (self._x, self._P, self._counts, self._raw)
            grown = [np.zeros((capacity, *a.shape[1:]), a.dtype) for a in state]
            for new, old in zip(grown, state, strict=True):
                new[:n] = old[:n]
            self._x, self._P, self._counts, self._raw = grown
        if detections > len(self._z):
            self._z = np.zeros((max(detections, 2 * len(self._z)), 7))

    def _detections(self, detections: Sequence[Detections]) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        """``(bev, z, half_height, raw score)`` of all batches stacked; refused if a batch is BEV only."""
        parts = [batch for batch in detections if len(batch)]
        for batch in parts:
            if not batch.boxes.has_height:
                raise ConfigError(f"ab3dmot with metric {self.settings.metric} needs 3-D boxes; "
                                  f"detector {batch.sensor or '(unnamed)'} gives BEV only")
        if not parts:
            return _NO_DETECTIONS
        boxes, raw = (parts[0].boxes, parts[0].score) if len(parts) == 1 else concatenate_batches(parts)
        return boxes.bev, boxes.z, boxes.half_height, raw

    def _assign(self, columns: tuple[NDArray, ...]) -> tuple[NDArray, NDArray, NDArray]:
        """``(affinity, rows, cols)``: the affinity of :func:`frame_start`'s box columns and the assigned pairs.

        The pairs are before the threshold: Hungarian on ``-affinity`` or greedy.
        """
        if len(columns[0]) == 0 or len(columns[3]) == 0:
            return _NO_AFFINITY, _NO_PAIRS, _NO_PAIRS
        if self._overlap is None:
            affinity = centre_affinity(columns[0], columns[1], columns[3], columns[4])
        else:
            affinity = self._overlap(*columns)
        if self.settings.algorithm == "hungarian":
            return affinity, *linear_sum_assignment(-affinity)
        return affinity, *greedy_assignment(affinity, self._threshold)

    def step(self, inputs: FrameInputs, detections: Sequence[Detections]) -> TrackEstimates:
        """One AB3DMOT frame: predict, (2022) compensate ego motion, associate, update, birth, report, delete."""
        bev, z, half_height, raw = self._detections(detections)
        s = self.settings
        n_det = len(raw)
        if self._n + n_det > len(self._x) or n_det > len(self._z):
            self._reserve(self._n + n_det, n_det)
        self._frame_count += 1
        ego = np.asarray(inputs.ego_from_previous, dtype=np.float64)
        horizon, motion = inputs.horizon, self._motion
        *columns, known = frame_start(self._x, self._P, self._counts, self._n, bev, z, half_height, self._z, ego,
                                      s.ego_compensation, np.asarray(inputs.future_ego, dtype=np.float64), horizon,
                                      motion)
        affinity, rows, cols = self._assign(columns)
        image = stacked_bbox2d(detections)
        if image is not None:
            self._keep_image_boxes(image, affinity, rows, cols)
        yaw = float(np.arctan2(motion[1, 0], motion[0, 0])) if known else 0.0   # NumPy's, as move_boxes
        ids, bev, z, half_height, score, a_bev, a_z, self._n, self._next_id = frame_finish(
            self._x, self._P, self._counts, self._raw, self._n, self._z, raw, affinity, rows, cols, self._threshold,
            self._next_id, self._frame_count <= s.min_hits, s.min_hits, s.max_age, not s.ego_compensation, ego,
            horizon, known, motion, yaw)
        # Without ego compensation (2019) the velocity is relative to the moving ego car: the prediction
        # removes the apparent velocity of a static point, or the true ego motion would count twice.
        predicted = {horizon: Boxes.trusted(a_bev, a_z, half_height)} if known else {}
        # The reported 2-D box is the last matched detection's, as the authors' code reports its stored info.
        bbox2d = self._image_boxes.read(ids, 1) if self._kept_boxes else None
        return TrackEstimates.trusted(inputs.frame, ids, Boxes.trusted(bev, z, half_height), score, predicted,
                                      bbox2d)

    def _keep_image_boxes(self, image: NDArray, affinity: NDArray, rows: NDArray, cols: NDArray) -> None:
        """Store this frame's detection image boxes under the ids of the tracks they update or start.

        Mirrors :func:`frame_finish`'s bookkeeping before it runs: pairs at or above the threshold update
        their track (internal id ``counts[track, 0]``), every other detection starts a track with the next
        ids in detection order.
        """
        self._kept_boxes = True
        self._image_boxes.store(self._counts[:, 0], image, affinity, rows, cols, self._threshold, self._next_id)


@hookimpl
def persistbench_trackers() -> list[TrackerSpec]:
    """The ``ab3dmot`` tracker."""
    return [TrackerSpec(
        name="ab3dmot",
        factory=AB3DMOT,
        params=AB3DMOTParams,
        summary="AB3DMOT (Weng et al.) 3-D Kalman + Hungarian baseline; presets 2019 (paper's) and 2022",
    )]
