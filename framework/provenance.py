"""What every input of a run was: ``metrics.json["data"]``, with the stand-ins listed.

Why apart from the runner: provenance is read by reports and by the persistence analysis as much as by a run,
and it only describes inputs the runner already resolved (detector, pose files, lidar source, input ledger).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from framework.api import Detector

if TYPE_CHECKING:
    from framework.runner import RunSettings


def lidar_provenance(source: Any, settings: RunSettings, scenes: list[tuple[int, int, int]]) -> str:
    from framework.lidar.sources import NO_PROVENANCE, REAL_PROVENANCE, simulated_provenance

    if source is None:
        return NO_PROVENANCE
    kinds = {source.kind(s) for s, _, _ in scenes}
    if kinds == {"real"}:
        return REAL_PROVENANCE
    if kinds <= {"simulated", "none"}:
        return simulated_provenance(settings.seed)
    return (f"mixed: real KITTI velodyne sweeps for some scenes, simulated [STAND-IN] (seed {settings.seed}) for "
            "the others (per scene in lidar_per_scene)")


def user_paths(spec: Any, values: dict[str, Any]) -> dict[str, str]:
    """Path-valued settings of a plugin that point outside the embedded data (key → path)."""
    from framework.identity import is_embedded_path
    from framework.validation import path_keys

    out = {}
    for key in path_keys(spec.params):
        value: Any = values
        for part in key.split("."):  # nested keys, e.g. fusion's camera_params.path
            value = value.get(part) if isinstance(value, dict) else None
        if isinstance(value, str) and value and not is_embedded_path(value):
            out[key] = value
    return out


def data_provenance(detector: Detector, pose_sources: set[str], lidar: Any, settings: RunSettings,
                    scenes: list[tuple[int, int, int]] | None = None, det_spec: Any = None,
                    input_files: dict[str, str] | None = None) -> dict[str, Any]:
    """What every input of a run was, with the stand-ins listed (``metrics.json["data"]``).

    Provenance follows the data: detections read from a user path name that path instead of the
    plugin's description of its embedded data, a user KITTI tree is named, and ``embedded`` says
    whether every file the run read is an unmodified embedded file (only then do reports put the
    paper's value beside the run).
    """
    from framework.identity import embedded_status, is_embedded_path

    scenes = scenes or []
    detections = detector.provenance + (" [STAND-IN]" if detector.is_stand_in else "")
    user_given = user_paths(det_spec, settings.detector) if det_spec is not None else {}
    if user_given:
        where = ", ".join(f"detector.{key}={path}" for key, path in sorted(user_given.items()))
        detections = f"user-supplied detections from {where} (read by the {settings.detector['name']} reader)"
    labels = "real: KITTI tracking training label_02"
    if not is_embedded_path(str(settings.dataset_root)):
        labels = f"KITTI tracking label_02 from the user tree {Path(settings.dataset_root).resolve()}"
    embedded, foreign = embedded_status(input_files) if input_files is not None else (False, ["(not recorded)"])
    kinds = {f"{s:04d}": (lidar.kind(s) if lidar is not None else "none") for s, _, _ in scenes}
    per_scene = lidar.summary() if lidar is not None else dict.fromkeys(kinds, "none")
    return {
        "labels": labels,
        "detections": detections,
        "ego_motion": "real: " + ", ".join(sorted(pose_sources)),
        "lidar": lidar_provenance(lidar, settings, scenes),
        "lidar_per_scene": per_scene,
        "stand_ins": [name for name, flag in (("detections", detector.is_stand_in),
                                              ("lidar", "simulated" in kinds.values())) if flag],
        "embedded": embedded,
        "not_embedded": foreign[:20] + ([f"... and {len(foreign) - 20} more"] if len(foreign) > 20 else []),
    }


__all__ = ["data_provenance", "lidar_provenance", "user_paths"]
