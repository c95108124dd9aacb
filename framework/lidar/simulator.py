"""Simulated HDL-64E sweeps of KITTI tracking and object frames (a stand-in for missing tracking lidar).

The sweeps are cached on disk by :mod:`framework.lidar.cache` and handed to runs by
:mod:`framework.lidar.sources` (``dataset.lidar``). This module also names the simulator's code
(:func:`simulator_code_digest`), which is part of the cache's directory key, so a changed kernel
never reuses sweeps simulated by the old one.
"""

from __future__ import annotations

import ast
import hashlib
import json
import logging
import math
from dataclasses import asdict, dataclass, field, replace
from functools import lru_cache
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from framework.kitti.calib import read_calibration
from framework.kitti.labels import read_tracking_labels
from framework.kitti.layout import KittiTrackingRoot
from framework.kitti.poses import load_ego_poses
from framework.lidar import scene as sc
from framework.lidar import static_world as sw
from framework.lidar.objects import object_paths, read_object_calibration, read_object_labels
from framework.lidar.raycast import cast_sweep
from framework.lidar.sensor import SensorParams

FloatArray = NDArray[np.float64]
log = logging.getLogger(__name__)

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
    world
        The rest of the world model's constants (car dropout, kerb band, foliage, shrubs, parked boxes;
        :class:`~framework.lidar.scene.SceneParams`). Its five fields named above are not used: the flat
        fields of these settings replace them (:meth:`scene_params`).
    version
        Names the simulator's behaviour in reports; the cache no longer depends on bumping it, because
        the directory key also holds :func:`simulator_code_digest`.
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
    world: sc.SceneParams = field(default_factory=sc.SceneParams)
    # 2: the road plane follows the labelled objects' bottoms; 3: kerb band, shrubs, volumetric foliage,
    # car dropout, 80 m range cut (issue 14)
    version: str = "lidar-sim-3"

    def scene_params(self) -> sc.SceneParams:
        """The scene part of these settings (:attr:`world` with the five flat scene fields put in)."""
        return replace(self.world, clutter_density=self.clutter_density, cabin_transparency=self.cabin_transparency,
                       ground_reflectivity=self.ground_reflectivity, ground_roughness=self.ground_roughness,
                       ground_slope=self.ground_slope)

    def model(self) -> FloatArray:
        """The physics vector of :func:`framework.lidar.raycast.cast_sweep`."""
        s = self.sensor
        return np.array([self.range_noise, self.detect_range, self.incidence_power, self.detect_steepness,
                         self.random_loss, s.min_range, s.max_range, self.world.foliage_cell], dtype=np.float64)

    def settings_hash(self) -> str:
        """16 hex digits of SHA-256 over every setting (the first half of the cache directory name)."""
        text = json.dumps(asdict(self), sort_keys=True, default=list)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def cache_key(self) -> str:
        """Cache directory name: ``<settings hash>-<first 12 hex digits of the simulator code digest>``.

        Two readable halves, so a directory says whether settings or code differ from another.
        """
        return f"{self.settings_hash()}-{simulator_code_digest()[:12]}"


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
            raise ValueError(f"sequence {self.sequence:04d}: frame {frame} outside the ego poses "
                             f"(0..{len(self.world_to_velo) - 1})")
        p = self.params
        gt = self.labels.get(frame)
        parts = [sc.ego_primitives(p.sensor), sw.world_to_frame(self.world_prims, self.world_to_velo[frame])]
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
    obstacles = sw.labelled_world_boxes([(labels[f].category, labels[f].boxes) for f in frames],
                                        [velo_to_world[f] @ b2v for f in frames])
    sensors, targets = [], []
    for f in frames[::SIGHT_FRAME_STEP]:
        world = sw.labelled_world_boxes([(labels[f].category, labels[f].boxes)], [velo_to_world[f] @ b2v])
        sensors.append(np.repeat(trajectory[f:f + 1, :2], len(world), axis=0))
        targets.append(world[:, :2])
    sight = sw.sight_segments(np.vstack(sensors), np.vstack(targets)) if sensors else None
    world = sw.build_static_world(trajectory, obstacles, params.seed, sequence, params.sensor,
                                  params.clutter_density, sight, params.scene_params())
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
    obstacles = sw.labelled_world_boxes([(category, boxes)], [b2v])
    sight = sw.sight_segments(np.zeros((len(obstacles), 2)), obstacles[:, :2])
    world = sw.build_static_world(trajectory, obstacles, params.seed, key, params.sensor, params.clutter_density,
                                  sight, params.scene_params())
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
# Simulator code digest
# ---------------------------------------------------------------------------------------------------

_PACKAGE_DIR = Path(__file__).resolve().parents[1]  # the ``framework`` package
_SIMULATOR_MODULE = "framework.lidar.simulator"


def _module_file(module: str) -> Path | None:
    """Source file of a ``framework`` module (``None`` for other packages and for names that are not modules)."""
    parts = module.split(".")
    if parts[0] != "framework":
        return None
    base = _PACKAGE_DIR.joinpath(*parts[1:])
    for candidate in ((base.with_suffix(".py"),) if len(parts) > 1 else ()) + (base / "__init__.py",):
        if candidate.is_file():
            return candidate
    return None


def _imported_names(path: Path, module: str) -> set[str]:
    """Every module name ``path`` imports anywhere (also inside functions), plus ``from X import y`` as ``X.y``."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_bytes(), filename=str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                parts = parts[:len(parts) - node.level + 1]
                target = ".".join(parts + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            names.add(target)
            names.update(f"{target}.{alias.name}" for alias in node.names)
    return names


def simulator_modules() -> list[Path]:
    """The ``framework`` source files a simulated sweep is computed by: the static import closure of this module.

    Why the closure and not "every file of ``framework/lidar``": a sweep also depends on code outside
    that folder (the label, calib and pose readers of ``framework/kitti``, the box geometry constants
    of ``framework/types``), and the plotting and validation modules in the folder do not change a
    sweep. The closure is found by parsing the sources (no list to keep up to date: a new module is
    included as soon as the simulator imports it); package ``__init__`` files along the way are in it.
    """
    seen: dict[str, Path] = {}
    todo = [_SIMULATOR_MODULE]
    while todo:
        module = todo.pop()
        parts = module.split(".")
        for depth in range(1, len(parts) + 1):  # a module imports its parent packages
            name = ".".join(parts[:depth])
            path = _module_file(name)
            if path is None or name in seen:
                continue
            seen[name] = path
            todo.extend(_imported_names(path, name))
    return sorted(set(seen.values()))


@lru_cache(maxsize=1)
def simulator_code_digest() -> str:
    """sha256 over the simulator's source files (:func:`simulator_modules`) and the numpy and numba versions.

    Computed once per process (~15 files, a few milliseconds). The library versions are in it because
    the ray caster's random draws and float rounding come from numba-compiled numpy code: sweeps are
    promised bit-identical for one key, so a new numba must not reuse sweeps of the old one.
    """
    import numba

    h = hashlib.sha256(f"numpy {np.__version__}; numba {numba.__version__}\n".encode())
    for path in simulator_modules():
        h.update(f"{path.relative_to(_PACKAGE_DIR.parent).as_posix()}\0".encode())
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


# ---------------------------------------------------------------------------------------------------
# Cache
# ---------------------------------------------------------------------------------------------------

#: File name of a sequence directory's manifest (JSON lines, one entry per simulated sweep).
