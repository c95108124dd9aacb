"""Typed per-frame records: frozen dataclasses whose fields are NumPy column arrays.

Why this shape (DESIGN.md §3.1): kernels (IoU, Kalman filters, numba loops) want contiguous
``(N, 5)`` float64 blocks, and names beat column offsets. Each record validates shapes, dtypes and
finiteness once in ``__post_init__`` and freezes its arrays, so a tracker cannot silently change
its input and a NaN is caught where it enters, not three modules later.

Two ways in (issue 17): the constructor copies and checks everything, which is what a third-party plugin
gets by default; ``trusted(...)`` wraps arrays the caller has just made itself (right dtype and shape, not
reused afterwards) without copying or checking, for the framework's and the built-in plugins' hot paths.
Trust is not blind: the runner checks every detector's and tracker's output once per frame at the plugin
boundary (:meth:`Detections.check`, :meth:`TrackEstimates.check`), whichever way it was built, so a
wrong trusted record still stops the run with a :class:`~framework.errors.PluginError` naming the plugin.

Coordinate frame used everywhere (SPEC "Conventions"): bird's-eye view (BEV) with x forward,
y left, z up, origin at the camera. KITTI rectified-camera labels map as x = z_cam, y = -x_cam,
heading = 3π/2 - rotation_y (wrapped to [-π, π)). **Box sizes are half-lengths and half-widths.**
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np
from numpy.typing import NDArray

from framework.columns import check_column, checked_extras, frozen_column, read_only
from framework.errors import RecordError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Columns of :attr:`Boxes.bev`.
BEV_COLUMNS = ("x", "y", "heading", "half_length", "half_width")


def wrap_angle(angle: NDArray | float) -> NDArray | float:
    """Wrap angles to [-π, π)."""
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi


@dataclass(frozen=True, slots=True)
class Boxes:
    """Oriented boxes in the BEV frame.

    Attributes
    ----------
    bev
        ``(N, 5)`` float64: x [m], y [m], heading [rad], half length [m], half width [m].
    z
        ``(N,)`` float64 box-centre height [m, up, camera origin], or ``None`` for BEV-only sources.
    half_height
        ``(N,)`` float64 half height [m], or ``None``.
    """

    bev: FloatArray
    z: FloatArray | None = None
    half_height: FloatArray | None = None

    def __post_init__(self) -> None:
        bev = frozen_column(self.bev, np.float64, "boxes", (5,))
        object.__setattr__(self, "bev", bev)
        for name in ("z", "half_height"):
            value = getattr(self, name)
            if value is not None:
                col = frozen_column(value, np.float64, name)
                if len(col) != len(bev):
                    raise RecordError(f"{name} has {len(col)} rows but boxes have {len(bev)}")
                object.__setattr__(self, name, col)
        if (bev[:, 3:5] < 0).any():
            raise RecordError("box half sizes must be non-negative")

    def __len__(self) -> int:
        return len(self.bev)

    @classmethod
    def trusted(cls, bev: FloatArray, z: FloatArray | None = None, half_height: FloatArray | None = None) -> Boxes:
        """Boxes around arrays the caller just made (float64, ``(N, 5)``/``(N,)``), not copied or checked.

        The arrays are made read-only; the caller must not keep writing into them. See the module docstring.
        """
        out = object.__new__(cls)
        object.__setattr__(out, "bev", read_only(bev))
        object.__setattr__(out, "z", None if z is None else read_only(z))
        object.__setattr__(out, "half_height", None if half_height is None else read_only(half_height))
        return out

    def check(self, name: str = "boxes") -> None:
        """Raise :class:`RecordError` unless these boxes satisfy what the constructor checks (no copy)."""
        check_column(self.bev, np.float64, name, None, (5,))
        for column in ("z", "half_height"):
            value = getattr(self, column)
            if value is not None:
                check_column(value, np.float64, f"{name} {column}", len(self.bev))
        if (self.bev[:, 3:5] < 0).any():
            raise RecordError("box half sizes must be non-negative")

    @property
    def has_height(self) -> bool:
        """True when both ``z`` and ``half_height`` are known (3-D boxes)."""
        return self.z is not None and self.half_height is not None

    def take(self, index: NDArray | slice) -> Boxes:
        """Rows ``index`` of these boxes, as new boxes (rows of checked boxes are valid: not checked again)."""
        return Boxes.trusted(
            self.bev[index],
            None if self.z is None else self.z[index],
            None if self.half_height is None else self.half_height[index],
        )

    @staticmethod
    def empty(with_height: bool = False) -> Boxes:
        """No boxes."""
        zero = np.zeros(0) if with_height else None
        return Boxes(np.zeros((0, 5)), zero, zero)

    @staticmethod
    def concatenate(parts: list[Boxes]) -> Boxes:
        """Stack several box sets (heights kept only if every part has them)."""
        if not parts:
            return Boxes.empty()
        bev = np.concatenate([p.bev for p in parts])  # rows of checked boxes: valid, so not checked again
        if all(p.has_height for p in parts):
            return Boxes.trusted(bev, np.concatenate([p.z for p in parts]),
                                 np.concatenate([p.half_height for p in parts]))
        return Boxes.trusted(bev)


@dataclass(frozen=True, slots=True)
class Detections:
    """One detector batch at one frame.

    Attributes
    ----------
    frame
        Frame index within the sequence.
    boxes
        The detected boxes.
    score
        ``(N,)`` the detector's raw score (any monotone scale; AB3DMOT reports it).
    probability
        ``(N,)`` calibrated probability that the detection is genuine (SPEC §1.4; PDFMHT uses it).
    covariance
        ``(N, 5, 5)`` measurement noise of (x, y, heading, half_length, half_width). Detectors own
        their noise model (SPEC §1.3) so that trackers stay detector-agnostic.
    sensor
        Name of the sensor batch ("pointrcnn", "camera", "laser6", ...). A multi-sensor detector
        returns several batches per frame, each applied as its own update (DESIGN §3.7).
    extras
        Per-row columns with checked length (e.g. a 2-D image box for fusion).
    """

    frame: int
    boxes: Boxes
    score: FloatArray
    probability: FloatArray
    covariance: FloatArray
    sensor: str = ""
    extras: Mapping[str, NDArray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.boxes)
        object.__setattr__(self, "score", frozen_column(self.score, np.float64, "detection score"))
        object.__setattr__(self, "probability", frozen_column(self.probability, np.float64, "detection probability"))
        covariance = frozen_column(self.covariance, np.float64, "detection covariance", (5, 5))
        object.__setattr__(self, "covariance", covariance)
        for name in ("score", "probability", "covariance"):
            if len(getattr(self, name)) != n:
                raise RecordError(f"detection {name} has {len(getattr(self, name))} rows, expected {n}")
        if np.any((self.probability < 0) | (self.probability > 1)):
            raise RecordError("detection probability must lie in [0, 1]")
        object.__setattr__(self, "extras", checked_extras(self.extras, n, "detection"))

    def __len__(self) -> int:
        return len(self.boxes)

    @classmethod
    def trusted(cls, frame: int, boxes: Boxes, score: FloatArray, probability: FloatArray, covariance: FloatArray,
                sensor: str = "", extras: Mapping[str, NDArray] | None = None) -> Detections:
        """A batch around arrays the caller just made, not copied or checked (see the module docstring)."""
        out = object.__new__(cls)
        for name, value in (("frame", frame), ("boxes", boxes), ("score", read_only(score)),
                            ("probability", read_only(probability)), ("covariance", read_only(covariance)),
                            ("sensor", sensor),
                            ("extras", MappingProxyType({k: read_only(v) for k, v in (extras or {}).items()}))):
            object.__setattr__(out, name, value)
        return out

    def check(self) -> None:
        """Raise :class:`RecordError` unless this batch satisfies what the constructor checks (no copy)."""
        self.boxes.check("detection boxes")
        n = len(self.boxes)
        check_column(self.score, np.float64, "detection score", n)
        check_column(self.probability, np.float64, "detection probability", n)
        check_column(self.covariance, np.float64, "detection covariance", n, (5, 5))
        if np.any((self.probability < 0) | (self.probability > 1)):
            raise RecordError("detection probability must lie in [0, 1]")
        for key, value in self.extras.items():
            if len(value) != n:
                raise RecordError(f"detection extra column {key!r} has {len(value)} rows, expected {n}")

    def take(self, index: NDArray) -> Detections:
        """The rows ``index`` of this batch."""
        return Detections(
            self.frame,
            self.boxes.take(index),
            self.score[index],
            self.probability[index],
            self.covariance[index],
            self.sensor,
            {k: v[index] for k, v in self.extras.items()},
        )

    @staticmethod
    def empty(frame: int, sensor: str = "") -> Detections:
        """A batch with no detections."""
        return Detections(frame, Boxes.empty(), np.zeros(0), np.zeros(0), np.zeros((0, 5, 5)), sensor)


@dataclass(frozen=True, slots=True)
class TrackEstimates:
    """What a tracker reports at one frame.

    Attributes
    ----------
    frame
        Frame index.
    track_id
        ``(N,)`` int64 identities, unique within the frame, stable over time.
    boxes
        Current estimates.
    score
        ``(N,)`` confidence in (0, 1]; the evaluation sweeps a threshold over it (SPEC §2.4). It
        must be positive because the matcher's cost is ``-score``.
    predicted
        Optional horizon (frames) → boxes aligned row by row with ``track_id``: the tracker's
        prediction of where each object will be ``horizon`` frames later, expressed in the BEV
        frame of that future frame (true future ego motion applied, paper footnote 1).
    bbox2d
        Optional ``(N, 4)`` float64 image box (x1, y1, x2, y2 px in camera 2) per row, typically the
        associated detection's (``Detections.extras["bbox2d"]``); a row of NaN means "none". Only the
        KITTI text output uses it (where none is given, the 3-D box's projection is written), so the
        standard KITTI 2-D evaluation sees the tracker's image box; the paper evaluation never reads it.
    """

    frame: int
    track_id: IntArray
    boxes: Boxes
    score: FloatArray
    predicted: Mapping[int, Boxes] = field(default_factory=dict)
    bbox2d: FloatArray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "track_id", frozen_column(self.track_id, np.int64, "track_id"))
        object.__setattr__(self, "score", frozen_column(self.score, np.float64, "estimate score"))
        if self.bbox2d is not None:
            object.__setattr__(self, "bbox2d", read_only(np.array(self.bbox2d, dtype=np.float64)))
        self._check_rows()
        object.__setattr__(self, "predicted", MappingProxyType(dict(self.predicted)))

    def _check_rows(self) -> None:
        """The rules across columns, for both ways in: equal lengths, unique ids, scores in (0, 1]."""
        n = len(self.boxes)
        if len(self.track_id) != n or len(self.score) != n:
            raise RecordError(f"track estimates: {len(self.track_id)} ids, {len(self.score)} scores, {n} boxes")
        if n > 1 and not (np.diff(np.sort(self.track_id)) != 0).all():
            raise RecordError(f"frame {self.frame}: track ids are not unique")
        if n and ((self.score <= 0).any() or (self.score > 1).any()):
            raise RecordError(f"frame {self.frame}: estimate scores must lie in (0, 1]")
        for horizon, boxes in self.predicted.items():
            if len(boxes) != n:
                raise RecordError(f"prediction at horizon {horizon} has {len(boxes)} rows, expected {n}")
        if self.bbox2d is not None:
            self._check_bbox2d(n)

    def _check_bbox2d(self, n: int) -> None:
        """``bbox2d``: float64 ``(n, 4)``, each row all NaN (none) or finite with x1 <= x2 and y1 <= y2."""
        b = self.bbox2d
        if not isinstance(b, np.ndarray) or b.dtype != np.float64 or b.shape != (n, 4):
            shape = getattr(b, "shape", None)
            raise RecordError(f"frame {self.frame}: bbox2d must be a float64 array of shape ({n}, 4), got "
                              f"{getattr(b, 'dtype', type(b).__name__)} {shape}")
        finite = np.isfinite(b)
        if not (finite.all(axis=1) | np.isnan(b).all(axis=1)).all():
            raise RecordError(f"frame {self.frame}: a bbox2d row must be 4 finite numbers or 4 NaN (none)")
        if ((b[:, 2] < b[:, 0]) | (b[:, 3] < b[:, 1])).any():
            raise RecordError(f"frame {self.frame}: bbox2d rows must have x1 <= x2 and y1 <= y2")

    def __len__(self) -> int:
        return len(self.boxes)

    @classmethod
    def trusted(cls, frame: int, track_id: IntArray, boxes: Boxes, score: FloatArray,
                predicted: Mapping[int, Boxes] | None = None, bbox2d: FloatArray | None = None) -> TrackEstimates:
        """Estimates around arrays the tracker just made, not copied or checked (see the module docstring)."""
        out = object.__new__(cls)
        object.__setattr__(out, "bbox2d", None if bbox2d is None else read_only(bbox2d))
        object.__setattr__(out, "frame", frame)
        object.__setattr__(out, "track_id", read_only(track_id))
        object.__setattr__(out, "boxes", boxes)
        object.__setattr__(out, "score", read_only(score))
        object.__setattr__(out, "predicted", MappingProxyType(dict(predicted or {})))
        return out

    def check(self) -> None:
        """Raise :class:`RecordError` unless these estimates satisfy what the constructor checks (no copy)."""
        self.boxes.check("estimate boxes")
        check_column(self.track_id, np.int64, "track_id", None)
        check_column(self.score, np.float64, "estimate score", None)
        for horizon, boxes in self.predicted.items():
            boxes.check(f"prediction at horizon {horizon}")
        self._check_rows()

    @staticmethod
    def empty(frame: int) -> TrackEstimates:
        """No estimates."""
        return TrackEstimates(frame, np.zeros(0, np.int64), Boxes.empty(), np.zeros(0))


@dataclass(frozen=True, slots=True)
class Calibration:
    """KITTI calibration of one sequence (rows as in the devkit).

    Attributes
    ----------
    P2
        ``(3, 4)`` projection of rectified camera-2 coordinates into the left colour image.
    R0_rect
        ``(3, 3)`` rectifying rotation.
    Tr_velo_to_cam
        ``(3, 4)`` velodyne → camera-0 (unrectified).
    Tr_imu_to_velo
        ``(3, 4)`` IMU/OXTS → velodyne.
    image_size
        (width, height) in pixels of camera 2; KITTI tracking images are 1242×375 on 2011_09_26.
    """

    P2: FloatArray
    R0_rect: FloatArray
    Tr_velo_to_cam: FloatArray
    Tr_imu_to_velo: FloatArray
    image_size: tuple[int, int] = (1242, 375)

    @staticmethod
    def _homogeneous(m: NDArray) -> FloatArray:
        out = np.eye(4)
        out[: m.shape[0], : m.shape[1]] = m
        return out

    @property
    def imu_to_rect(self) -> FloatArray:
        """``(4, 4)`` IMU → rectified camera (R0_rect · Tr_velo_to_cam · Tr_imu_to_velo)."""
        h = self._homogeneous
        return h(self.R0_rect) @ h(self.Tr_velo_to_cam) @ h(self.Tr_imu_to_velo)

    @property
    def velo_to_rect(self) -> FloatArray:
        """``(4, 4)`` velodyne → rectified camera."""
        h = self._homogeneous
        return h(self.R0_rect) @ h(self.Tr_velo_to_cam)


#: ``(4, 4)`` rectified camera (x right, y down, z forward) → BEV frame (x forward, y left, z up).
RECT_TO_BEV = np.array([[0.0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, 0], [0, 0, 0, 1]])


@dataclass(frozen=True, slots=True)
class SequenceInfo:
    """What a detector or tracker may know about a sequence before its first frame.

    Attributes
    ----------
    sequence
        KITTI sequence number (0..20 for training).
    frames
        ``(F,)`` the frame indices that will be processed, ascending and contiguous.
    calibration
        The sequence's calibration.
    ego_poses
        ``(n_frames, 4, 4)`` IMU pose of every frame of the sequence in the frame-0 IMU frame
        (KITTI devkit convention), indexed by absolute frame number.
    seed
        Seed for any randomness of this sequence (derive with ``numpy.random.default_rng``).
    """

    sequence: int
    frames: IntArray
    calibration: Calibration
    ego_poses: FloatArray
    seed: int = 0

    def bev_motion(self, frame_from: int, frame_to: int) -> FloatArray:
        """``(4, 4)`` transform of BEV coordinates at ``frame_from`` into BEV coordinates at ``frame_to``.

        Composes pose_to⁻¹ · pose_from in IMU coordinates with the calibrated IMU → camera →
        BEV change of frame, so the IMU-to-camera lever arm is respected (the authors' code applies
        the IMU-frame transform directly to camera-frame states; see SPEC §1.2).
        """
        imu_to_bev = RECT_TO_BEV @ self.calibration.imu_to_rect
        imu_motion = np.linalg.solve(self.ego_poses[frame_to], self.ego_poses[frame_from])
        return imu_to_bev @ imu_motion @ np.linalg.inv(imu_to_bev)


@dataclass(frozen=True, slots=True)
class FrameInputs:
    """Everything the runner hands to a detector and a tracker at one frame.

    Attributes
    ----------
    frame
        Frame index.
    ego_from_previous
        ``(4, 4)`` BEV motion from the previous frame's BEV frame into this one (identity at the
        first frame of a run).
    future_ego
        ``(H, 4, 4)``: element h-1 maps BEV frame ``frame + h - 1`` into ``frame + h`` (true future
        ego motion, used only to place 1-second predictions, paper footnote 1). Shorter than the
        prediction horizon near the end of the sequence.
    lidar
        ``(M, 4)`` float32 velodyne points (x, y, z, reflectance) or ``None``.
    lidar_is_stand_in
        True when ``lidar`` is simulated, so every result derived from it can say so.
    tile_mask
        ``(20, 32)`` bool: the 3 m tiles the detector processed this frame (track-before-detect, SPEC §6),
        or ``None`` when it processed everything. Unprocessed tiles carry no negative information.
    horizon
        Frames ahead a tracker reports its prediction for (``TrackEstimates.predicted[horizon]``), 0 for
        none. It is the evaluation's ``eval.prediction_frames`` (10 = 1 s at 10 Hz), the one place the
        horizon is set: a tracker with its own horizon would write predictions the evaluation never reads.
    """

    frame: int
    ego_from_previous: FloatArray
    future_ego: FloatArray
    lidar: NDArray[np.float32] | None = None
    lidar_is_stand_in: bool = False
    tile_mask: NDArray[np.bool_] | None = None
    horizon: int = 0
