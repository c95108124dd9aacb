"""Simulated HDL-64E sweeps of KITTI tracking and object frames, their disk cache, and lidar sources.

Why a cache keyed by a settings hash: a sweep costs tens of milliseconds but a paper run touches a
few thousand frames per configuration; the cache stores the same ``.bin`` format as a KITTI
download under ``<cache_dir>/<settings hash>/NNNN/NNNNNN.bin`` so a rerun reads instead of
simulating, and any change of a simulator constant (or of :attr:`SimulatorParams.version`) gives a
new directory instead of silently reusing stale sweeps. Each sequence directory also records a
digest of the label/calib/pose files it was simulated from (``inputs.sha256``): a different tree
with the same sequence number re-simulates.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from framework.errors import InputError
from framework.io import atomic_path, atomic_write_text
from framework.kitti.calib import read_calibration
from framework.kitti.labels import read_tracking_labels
from framework.kitti.layout import KittiTrackingRoot
from framework.kitti.lidar import POINT_BYTES, read_velodyne, velodyne_path
from framework.kitti.poses import ego_poses_path, load_ego_poses
from framework.lidar import scene as sc
from framework.lidar.objects import object_paths, read_object_calibration, read_object_labels
from framework.lidar.raycast import cast_sweep
from framework.lidar.sensor import SensorParams

FloatArray = NDArray[np.float64]

#: Sequence key of KITTI object frame ``i`` in seeds (keeps object frames apart from tracking sequences).
OBJECT_SEQUENCE_BASE = 100_000
#: Sight lines to labelled objects are taken from every this many frames of a tracking drive (keeps
#: clutter from hiding labelled objects at a bounded cost; objects move little in 0.5 s).
SIGHT_FRAME_STEP = 5


@dataclass(frozen=True, slots=True)
class SimulatorParams:
    """Every constant a simulated sweep depends on (hashed into the cache key).

    Attributes
    ----------
    seed
        Seed of the scene clutter, paints, ground and every per-beam random draw.
    sensor
        Scanner geometry, :class:`~framework.lidar.sensor.SensorParams`.
    clutter_density
        Multiplier of the static-clutter rates (0 = no clutter).
    range_noise
        Standard deviation of the Gaussian range noise [m]; the HDL-64E S2 is specified < 2 cm
        (1σ), KITTI sweeps show ~2–3 cm on flat walls.
    detect_range
        Range [m] at which a normal-incidence surface of reflectivity 1 is detected with
        probability ½ (before ``random_loss``); tuned against the range histogram (40–80 m bin) and
        the points on each car versus distance.
    incidence_power
        Exponent k of cos(incidence)^k in the received power: sets how fast grazing ground thins out
        (fraction of ground returns, 10–40 m bins).
    detect_steepness
        Slope of the logistic detection curve in log power (larger = sharper range cut-off).
    random_loss
        Probability that any return is lost regardless of power (real sweeps miss ~1–2 % of beams
        even on near walls; points per ring of the fully-hit lower lasers).
    cabin_transparency, ground_reflectivity, ground_roughness, ground_slope
        Scene constants, see :class:`~framework.lidar.scene.SceneParams`.
    version
        Bumped whenever the simulator's code changes its output, so old caches are not reused.
    """

    seed: int = 0
    sensor: SensorParams = field(default_factory=SensorParams)
    clutter_density: float = 1.0
    range_noise: float = 0.025
    detect_range: float = 250.0
    incidence_power: float = 0.5
    detect_steepness: float = 2.0
    random_loss: float = 0.015
    cabin_transparency: float = 0.5
    ground_reflectivity: float = 0.15
    ground_roughness: float = 0.02
    ground_slope: float = 0.005
    version: str = "lidar-sim-2"  # 2: the road plane follows the labelled objects' bottoms

    def scene_params(self) -> sc.SceneParams:
        """The scene part of these settings."""
        return sc.SceneParams(self.clutter_density, self.cabin_transparency, self.ground_reflectivity,
                              self.ground_roughness, self.ground_slope)

    def model(self) -> FloatArray:
        """The physics vector of :func:`framework.lidar.raycast.cast_sweep`."""
        s = self.sensor
        return np.array([self.range_noise, self.detect_range, self.incidence_power, self.detect_steepness,
                         self.random_loss, s.min_range, s.max_range], dtype=np.float64)

    def settings_hash(self) -> str:
        """16 hex digits of SHA-256 over every setting (the cache directory name)."""
        text = json.dumps(asdict(self), sort_keys=True, default=list)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def _sweep_seed(seed: int, sequence: int, frame: int) -> int:
    digest = hashlib.sha256(f"{seed}/{sequence}/{frame}".encode()).digest()
    return int.from_bytes(digest[:8], "little") >> 1


def cast(scene: sc.Scene, params: SimulatorParams, sweep_seed: int, with_ids: bool = False
         ) -> NDArray[np.float32] | tuple[NDArray[np.float32], NDArray[np.int64]]:
    """Ray-cast one scene with the sensor of ``params`` → ``(M, 4)`` float32 (and hit rows if asked)."""
    sensor = params.sensor
    az = sensor.azimuths()
    step = math.radians(sensor.azimuth_step_deg)
    points, ids = cast_sweep(np.ascontiguousarray(scene.prims, dtype=np.float64),
                             np.ascontiguousarray(scene.ground, dtype=np.float64), sensor.elevations(),
                             float(az[0]), step, len(az), int(sweep_seed), params.model())
    return (points, ids) if with_ids else points


# ---------------------------------------------------------------------------------------------------
# Tracking drives
# ---------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class TrackingDrive:
    """One tracking sequence's inputs and its static world, built once and reused for every frame."""

    sequence: int
    labels: dict
    calibration: object
    world_to_velo: FloatArray  # (F, 4, 4)
    world_prims: FloatArray
    params: SimulatorParams

    def scene(self, frame: int) -> sc.Scene:
        """The scene of ``frame`` in its velodyne frame."""
        if not 0 <= frame < len(self.world_to_velo):
            raise InputError(None, f"sequence {self.sequence:04d}: frame {frame} outside the ego poses "
                                   f"(0..{len(self.world_to_velo) - 1})")
        p = self.params
        gt = self.labels.get(frame)
        parts = [sc.ego_primitives(p.sensor), sc.world_to_frame(self.world_prims, self.world_to_velo[frame])]
        if gt is not None and len(gt):
            parts.append(sc.label_primitives(gt.category, gt.boxes, self.calibration, gt.track_id, p.seed,
                                             self.sequence, p.scene_params()))
        ground = sc.ground_row(p.seed, self.sequence, p.sensor, p.scene_params(),
                               np.linalg.inv(self.world_to_velo[frame]))
        if gt is not None and len(gt):
            ground = sc.ground_on_labels(ground, gt.category, gt.boxes, self.calibration)
        return sc.Scene(np.vstack(parts), ground)


@lru_cache(maxsize=8)
def tracking_drive(root: str, sequence: int, params: SimulatorParams) -> TrackingDrive:
    """Read labels, calib and poses of ``sequence`` under ``root`` and build its static world (cached)."""
    tree = KittiTrackingRoot(root)
    labels = read_tracking_labels(tree.label_path(sequence))
    calib = read_calibration(tree.calib_path(sequence))
    poses = load_ego_poses(root, sequence)
    imu_to_velo = np.eye(4)
    imu_to_velo[:3, :] = calib.Tr_imu_to_velo
    world_to_velo = imu_to_velo[None] @ np.linalg.inv(poses)
    velo_to_world = np.linalg.inv(world_to_velo)
    trajectory = velo_to_world[:, :3, 3]
    b2v = sc.bev_to_velo(calib)
    frames = [f for f in sorted(labels) if f < len(poses)]
    obstacles = sc.labelled_world_boxes([(labels[f].category, labels[f].boxes) for f in frames],
                                        [velo_to_world[f] @ b2v for f in frames])
    sensors, targets = [], []
    for f in frames[::SIGHT_FRAME_STEP]:
        world = sc.labelled_world_boxes([(labels[f].category, labels[f].boxes)], [velo_to_world[f] @ b2v])
        sensors.append(np.repeat(trajectory[f:f + 1, :2], len(world), axis=0))
        targets.append(world[:, :2])
    sight = sc.sight_samples(np.vstack(sensors), np.vstack(targets)) if sensors else None
    world = sc.build_static_world(trajectory, obstacles, params.seed, sequence, params.sensor,
                                  params.clutter_density, sight)
    return TrackingDrive(sequence, labels, calib, world_to_velo, world, params)


def simulate_tracking_frame(root: str | Path, sequence: int, frame: int, params: SimulatorParams | None = None
                            ) -> NDArray[np.float32]:
    """Simulated ``(M, 4)`` float32 sweep of KITTI tracking ``sequence``/``frame`` under ``root``."""
    params = params or SimulatorParams()
    drive = tracking_drive(str(Path(root).resolve()), int(sequence), params)
    return cast(drive.scene(int(frame)), params, _sweep_seed(params.seed, sequence, frame))


# ---------------------------------------------------------------------------------------------------
# Object frames
# ---------------------------------------------------------------------------------------------------

def object_scene(object_root: str | Path, index: int, params: SimulatorParams) -> sc.Scene:
    """Scene of KITTI object frame ``index``: its own labels and calib, a straight drive, no poses."""
    paths = object_paths(object_root, index)
    category, boxes = read_object_labels(paths["label"])
    calib = read_object_calibration(object_root, index)
    key = OBJECT_SEQUENCE_BASE + index
    trajectory = np.column_stack([np.linspace(-60.0, 130.0, 96), np.zeros(96), np.zeros(96)])
    b2v = sc.bev_to_velo(calib)
    obstacles = sc.labelled_world_boxes([(category, boxes)], [b2v])
    sight = sc.sight_samples(np.zeros((len(obstacles), 2)), obstacles[:, :2])
    world = sc.build_static_world(trajectory, obstacles, params.seed, key, params.sensor, params.clutter_density,
                                  sight)
    labelled = sc.label_primitives(category, boxes, calib, np.arange(len(boxes)), params.seed, key,
                                   params.scene_params())
    ground = sc.ground_on_labels(sc.ground_row(params.seed, key, params.sensor, params.scene_params(), np.eye(4)),
                                 category, boxes, calib)
    return sc.Scene(np.vstack([sc.ego_primitives(params.sensor), world, labelled]), ground)


def simulate_object_frame(object_root: str | Path, index: int, params: SimulatorParams | None = None
                          ) -> NDArray[np.float32]:
    """Simulated ``(M, 4)`` float32 sweep of KITTI object frame ``index`` under ``object_root``."""
    params = params or SimulatorParams()
    return cast(object_scene(object_root, index, params), params,
                _sweep_seed(params.seed, OBJECT_SEQUENCE_BASE + index, 0))


# ---------------------------------------------------------------------------------------------------
# Cache and sources
# ---------------------------------------------------------------------------------------------------

def _inputs_digest(root: Path, sequence: int) -> str:
    tree = KittiTrackingRoot(root)
    h = hashlib.sha256()
    for path in (tree.label_path(sequence), tree.calib_path(sequence), ego_poses_path(root, sequence)):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


class LidarCache:
    """Simulated sweeps on disk: ``<cache_dir>/<settings hash>/NNNN/NNNNNN.bin`` (KITTI ``.bin`` format).

    Attributes
    ----------
    directory
        ``<cache_dir>/<settings hash>``.
    simulated
        Number of sweeps this object had to simulate (cache misses); tests use it.
    """

    def __init__(self, cache_dir: str | Path, params: SimulatorParams | None = None) -> None:
        self.params = params or SimulatorParams()
        self.directory = Path(cache_dir) / self.params.settings_hash()
        self.simulated = 0
        self._checked: dict[tuple[str, int], bool] = {}

    def path(self, sequence: int, frame: int) -> Path:
        """Cache file of one tracking frame."""
        return self.directory / f"{sequence:04d}" / f"{frame:06d}.bin"

    def _check_inputs(self, root: Path, sequence: int) -> None:
        key = (str(root), sequence)
        if key in self._checked:
            return
        digest = _inputs_digest(root, sequence)
        stamp = self.directory / f"{sequence:04d}" / "inputs.sha256"
        if not stamp.is_file() or stamp.read_text().strip() != digest:
            for stale in stamp.parent.glob("*.bin"):
                stale.unlink()
            atomic_write_text(stamp, digest + "\n")
        self._checked[key] = True

    def sweep(self, root: str | Path, sequence: int, frame: int) -> NDArray[np.float32]:
        """The cached sweep of ``sequence``/``frame`` under ``root``, simulated and stored on a miss."""
        root = Path(root).resolve()
        self._check_inputs(root, sequence)
        path = self.path(sequence, frame)
        if path.is_file() and path.stat().st_size % POINT_BYTES == 0 and path.stat().st_size > 0:
            return read_velodyne(path)
        points = simulate_tracking_frame(root, sequence, frame, self.params)
        self.simulated += 1
        with atomic_path(path) as tmp:
            points.astype("<f4").tofile(tmp)
        return points


class LidarSource(Protocol):
    """What the runner asks for a frame's sweep."""

    is_stand_in: bool

    def sweep(self, sequence: int, frame: int) -> NDArray[np.float32] | None: ...


class RealLidar:
    """Sweeps of a full KITTI download (``training/velodyne/NNNN/NNNNNN.bin`` under ``root``)."""

    is_stand_in = False

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)

    def sweep(self, sequence: int, frame: int) -> NDArray[np.float32]:
        """Read one sweep; a missing file is an :class:`InputError` naming it."""
        path = velodyne_path(self.root, sequence, frame)
        if not path.is_file():
            raise InputError(path, f"velodyne sweep not found (dataset.lidar=real needs "
                                   f"{self.root}/training/velodyne/NNNN/NNNNNN.bin; use dataset.lidar=simulated "
                                   f"for the stand-in)")
        return read_velodyne(path)


class SimulatedLidar:
    """Simulated, disk-cached stand-in sweeps."""

    is_stand_in = True

    def __init__(self, root: str | Path, cache_dir: str | Path, params: SimulatorParams | None = None) -> None:
        self.root = Path(root)
        self.cache = LidarCache(cache_dir, params)

    def sweep(self, sequence: int, frame: int) -> NDArray[np.float32]:
        """Cached or freshly simulated sweep."""
        return self.cache.sweep(self.root, sequence, frame)


class NoLidar:
    """No lidar: every sweep is ``None``."""

    is_stand_in = False

    def sweep(self, sequence: int, frame: int) -> None:
        """Always ``None``."""
        return None


def source_for(setting: Literal["real", "simulated", "none"], root: str | Path, cache_dir: str | Path,
               params: SimulatorParams | None = None) -> LidarSource:
    """The lidar source of ``dataset.lidar`` = ``setting``.

    Raises
    ------
    InputError
        An unknown setting.
    """
    if setting == "real":
        return RealLidar(root)
    if setting == "simulated":
        return SimulatedLidar(root, cache_dir, params)
    if setting == "none":
        return NoLidar()
    raise InputError(None, f"dataset.lidar: expected real, simulated or none, got {setting!r}")
