"""PDFMHT with a camera detector and sparse lidar lasers: the paper's fused tracker (SPEC §5.3–5.6).

(Named ``multisensor`` rather than ``fusion`` so that it is not confused with the ``fusion`` *detector*,
:mod:`plugins.detectors.fusion`, which hands this loop its batches; issue 16.)

A fused frame arrives as several batches: one camera batch (``sensor="camera"``, from ``mono3d`` or
``monogrnet``) and one batch per laser (``sensor="laser<ring>"``, from ``sparse_lidar``, with
``extras["fragment"]`` marking position-only fragments). Per frame:

1. prediction and visibility exactly as the single-sensor tracker (:meth:`PDFMHT.predict_and_view`),
   plus each laser's detectability chain and the *laser occupancy grid*;
2. **camera update**: the ordinary PDFMHT association (the v2 cost, occupancy and genuity) with
   each object's **range bias** b: a camera detection of an object at p is expected at b·p, and
   a match updates the object with the debiased z/b (SPEC §5.1: MonoGRNet is off "by around
   10 %" along the line of sight and accurate laterally);
3. **one update per laser**, in ring order, each its own single-hypothesis association, so every
   laser obeys one-measurement-per-object (paper, "Tracking with Fused Detectors"). A laser's
   per-object visibility is the camera-view visibility times a beam-height factor; its miss
   term uses that laser's own detectability; a measurement's "new or clutter" term is
   log(laser occupancy) + a box or fragment constant. Unmatched lidar measurements never start
   objects (lidar-only objects are not tracked); a box match sets existence to 1, a fragment
   match keeps it (SPEC §5.4). Lidar matches never touch genuity (camera-only genuity);
4. the laser occupancy grid remembers where lidar returns keep appearing (+0.5 per measurement in
   a tile, then ×0.5, clipped to [0.05, 1]), so persistent non-vehicle segments are explained as
   clutter rather than matched to camera objects. Without genuity the additions are off, as the
   authors' NOFAKES (SPEC §5.6);
5. the range bias of every object matched by both the camera and a laser this frame moves toward
   r_camera / r_updated with a fixed (steady-state) gain.

Decisions where the authors' fused code is missing or differs (SPEC §5.1, §7):

* **single hypothesis** (the authors' fused tracker was an MHT; its bias-augmented single tracker
  is not in their repository). ``tracker.hypotheses > 1`` with laser batches is refused;
* the range bias is a per-object *feature* with a fixed gain, not an eighth Kalman state: the
  paper calls it "a steady-state bias feature", and the exact equations are not recoverable;
* the camera keeps the v2 costs and genuity of the single-sensor tracker (the fused code's
  log-rate −4 and logit-averaged genuity belong to its older MHT); only the lidar uses the fused
  code's constants. Camera-only and fused runs then differ only by the lasers, which is the
  comparison the paper's table makes;
* a laser's visibility uses the tracks' line-of-sight shadows (the tracker's ``visibility``
  setting), not a per-ring occlusion map, times the beam-height factor of SPEC §5.3 evaluated at
  the object's near edge; a beam under 0.2 m at that range has hit the road first and gets the
  lowest factor (SPEC lists only the upper bounds).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from framework.api import ConfigError, Detections, FrameInputs
from framework.errors import RecordError
from framework.geometry.grid import GridSpec
from framework.lidar.points import ring_elevations
from plugins.trackers.pdfmht import motion
from plugins.trackers.pdfmht.association import best_pairs
from plugins.trackers.pdfmht.camera import FrameView, check_tiles_of, in_check_tiles
from plugins.trackers.pdfmht.integrator import Integrator
from plugins.trackers.pdfmht.occupancy import OccupancyGrid, OccupancyParams
from plugins.trackers.pdfmht.params import PDFMHTParams
from plugins.trackers.pdfmht.slots import Slots

#: Mixing kernel of the laser occupancy grid (SPEC §5.3): stickier than the camera grid's.
LASER_KERNEL = ((0.005, 0.02, 0.005), (0.02, 0.9, 0.02), (0.005, 0.02, 0.005))
#: KITTI's elevation correction of the nominal ring angles (SPEC §5.1): tan(e) − 0.02.
ELEVATION_TAN_CORRECTION = 0.02
#: Batches whose sensor name starts with this are lidar lasers: PDFMHT gives them to :class:`LaserUpdate`.
LASER_PREFIX = "laser"


def ring_of(sensor: str) -> int:
    """The ring index of a laser batch named ``laser<ring>``."""
    try:
        ring = int(sensor[len(LASER_PREFIX):])
    except ValueError:
        raise RecordError(f"laser batch sensor names must be 'laser<ring>', got {sensor!r}") from None
    if not 0 <= ring < 64:
        raise RecordError(f"laser ring must lie in 0..63, got {sensor!r}")
    return ring


def split_batches(batches: Sequence[Detections]) -> tuple[list[Detections], list[Detections]]:
    """(camera batches, laser batches) of a frame; every laser batch is checked before any is used."""
    lasers = [b for b in batches if b.sensor.startswith(LASER_PREFIX)]
    if not lasers:
        return list(batches), lasers
    for b in lasers:
        ring_of(b.sensor)
        if "fragment" not in b.extras:
            raise RecordError(f"laser batch {b.sensor!r} needs extras['fragment'] (box or fragment per row)")
    return [b for b in batches if not b.sensor.startswith(LASER_PREFIX)], lasers


def beam_factor(ranges: NDArray, ring: int, lidar_height: float, heights: Sequence[float],
                factors: Sequence[float]) -> NDArray:
    """Visibility factor of ring ``ring`` for objects whose near edge is at ``ranges`` [m] (SPEC §5.3).

    The beam's height above a flat road at that range is lidar_height + range·tan(e) with the
    corrected elevation e; a beam passing above the car (or under it, having hit the road first)
    rarely returns from it.
    """
    slope = math.tan(ring_elevations()[ring]) - ELEVATION_TAN_CORRECTION
    h = lidar_height + np.maximum(ranges, 0.0) * slope
    out = np.full(len(h), float(factors[-1]))
    for k in range(len(heights) - 1):
        out[(h >= heights[k]) & (h < heights[k + 1])] = factors[k]
    return out


class Fusion:
    """The fused tracker's laser occupancy grid, laser updates and range-bias step (module docstring, steps 1, 3–5).

    The per-object parts (range bias, each laser's detectability) live in the tracker's
    :class:`.slots.Slots` record; this holds what is per grid and per frame.
    """

    def __init__(self, params: PDFMHTParams, spec: GridSpec, check: NDArray, slots: Slots, rules: Integrator) -> None:
        if params.hypotheses > 1:
            raise ConfigError("camera + lidar fusion runs single-hypothesis PDFMHT: set tracker.hypotheses=1")
        lo, hi = params.fusion_laser_occupancy_range
        if not 0 < lo <= hi:
            raise ConfigError(f"tracker.fusion_laser_occupancy_range must be 0 < lo ≤ hi, got {[lo, hi]}")
        if len(params.fusion_beam_heights) != len(params.fusion_beam_factors):
            raise ConfigError("tracker.fusion_beam_heights and fusion_beam_factors must have the same length")
        self.params, self.spec, self.slots = params, spec, slots
        self.laser_grid = OccupancyGrid(spec, OccupancyParams(kernel=LASER_KERNEL, outer=1.0, entry=0.0,
                                                              host_tiles=(), initial=1.0))
        self.laser = LaserUpdate(params, spec, check, slots, rules, self.laser_grid)

    def reset(self) -> None:
        """New sequence: laser grid never observed (the slots are reset by the tracker)."""
        self.laser_grid.reset()

    def start_frame(self, inputs: FrameInputs) -> None:
        """Step 1: each laser's detectability chain and the laser grid predicted."""
        p = self.params
        a = p.detectability_timestep_ratio if p.detectability else p.no_detectability_ratio
        for d in self.slots.lasers.values():
            d *= 1.0 - a
            d += a * p.fusion_laser_detectability
        self.laser_grid.reorient(inputs.ego_from_previous)
        self.laser_grid.predict()
        self.laser.start_frame()

    def end_frame(self, camera_slots: NDArray, camera_range: NDArray) -> None:
        """Steps 4–5: laser occupancy evidence, then the range bias of objects matched by camera and a laser."""
        p, s = self.params, self.slots
        evidence = self.laser.evidence
        self._laser_evidence(np.concatenate(evidence) if evidence else np.zeros((0, 2)))
        both = self.laser.matched[camera_slots] & s.alive[camera_slots]
        if both.any():
            slots = camera_slots[both]
            r_now = np.maximum(np.hypot(s.mean[slots, 0], s.mean[slots, 1]), 1.0)
            lo, hi = p.fusion_bias_range
            b = s.bias[slots]
            s.bias[slots] = np.clip(b + p.fusion_bias_gain * (camera_range[both] / r_now - b), lo, hi)

    def _laser_evidence(self, centres: NDArray) -> None:
        """+evidence per lidar measurement in its tile, then × decay, clipped (SPEC §5.3 step 4)."""
        p, g = self.params, self.spec
        values = np.array(self.laser_grid.values)
        if p.genuity and len(centres):
            i = np.floor((centres[:, 0] - g.x0) / g.tile).astype(np.int64)
            j = np.floor((centres[:, 1] - g.y0) / g.tile).astype(np.int64)
            inside = (i >= 0) & (i < g.nx) & (j >= 0) & (j < g.ny)
            np.add.at(values, (i[inside], j[inside]), p.fusion_laser_evidence)
        lo, hi = p.fusion_laser_occupancy_range
        self.laser_grid.assign(np.clip(values * p.fusion_laser_decay, lo, hi))


class LaserUpdate:
    """Step 3 for one laser batch: its own single-hypothesis association of boxes and fragments.

    Over a frame it gathers ``matched`` (slots matched by any laser) and ``evidence`` (the centres
    of every laser measurement) for :meth:`Fusion.end_frame`.
    """

    def __init__(self, params: PDFMHTParams, spec: GridSpec, check: NDArray, slots: Slots, rules: Integrator,
                 laser_grid: OccupancyGrid) -> None:
        self.params, self.spec, self.check, self.slots, self.rules = params, spec, check, slots, rules
        self.laser_grid = laser_grid
        self.start_frame()

    def start_frame(self) -> None:
        """No laser has matched anything yet this frame."""
        self.matched = np.zeros(self.params.n_objects, bool)
        self.evidence: list[NDArray] = []

    def update(self, inputs: FrameInputs, view: FrameView, batch: Detections) -> None:
        """Associate one laser's boxes and fragments (module docstring, step 3)."""
        p, s = self.params, self.slots
        ring = ring_of(batch.sensor)
        d = s.lasers.setdefault(batch.sensor, np.ones(p.n_objects))
        keep = in_check_tiles(batch.boxes.bev, check_tiles_of(self.check, inputs), self.spec.x0, self.spec.y0,
                              self.spec.tile)
        bev = np.ascontiguousarray(batch.boxes.bev[keep])
        noise = np.ascontiguousarray(batch.covariance[keep])
        fragment = np.asarray(batch.extras["fragment"], bool)[keep]
        rows = np.flatnonzero(s.alive)
        self.evidence.append(bev[:, :2])
        if len(bev) == 0 or len(rows) == 0:
            if len(rows):
                self.rules.missed(s, rows, self._visibility(rows, ring, view), d)
            return
        # a laser box is an axis (one ring cannot tell front from back): no penalty for the flip
        nll = motion.nll_matrix(s.mean, s.cov, rows, bev, noise, p.gate_sigma ** 2, p.flip_tolerance, 0.0)
        vis = self._visibility(rows, ring, view)
        miss = self.rules.miss_odds(s, rows, vis, d)
        occ = np.maximum(self.laser_grid.occupancy_at(bev[:, :2]), p.fusion_laser_occupancy_range[0])
        rate = np.where(fragment, p.fusion_fragment_log_rate, p.fusion_box_log_rate)
        new = np.log(occ) + rate - motion.peak_nll_of_doubled_noise(noise)
        cost = nll + miss[:, None] + new[None, :]
        cost[nll >= motion.GATED] = motion.GATED
        pair_rows, pair_cols = best_pairs(cost)
        slots = rows[pair_rows]
        if len(slots):
            motion.update(s.mean, s.cov, slots, bev[pair_cols], noise[pair_cols], p.flip_tolerance)
            d[slots] = 1.0
            boxes = slots[~fragment[pair_cols]]
            s.exist[boxes] = 1.0  # a fragment match keeps the previous existence (SPEC §5.4)
        missed = np.ones(len(rows), bool)
        missed[pair_rows] = False
        if missed.any():
            self.rules.missed(s, rows[missed], vis[missed], d)
        self.matched[slots] = True

    def _visibility(self, rows: NDArray, ring: int, view: FrameView) -> NDArray:
        """Camera-view visibility × the laser's beam-height factor at each object's near edge."""
        p, s = self.params, self.slots
        near = np.hypot(s.mean[rows, 0], s.mean[rows, 1]) - np.abs(s.mean[rows, 3])
        factor = beam_factor(near, ring, p.fusion_lidar_height, p.fusion_beam_heights, p.fusion_beam_factors)
        return view.object_visibility[rows] * factor
