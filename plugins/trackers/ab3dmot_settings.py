"""The settings of tracker ``ab3dmot``: the two presets (SPEC §3.1, §3.2), the config keys and their checks.

Why a module of its own: which constants differ between the 2019 code the paper compared against and
the 2022 refactor is the question a reader of a result asks first; it is answered here, in one table
(:data:`PRESETS`), apart from the filter and the association that use the constants (:mod:`.ab3dmot`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from framework.api import ConfigError, param

METRICS = ("iou_3d", "giou_3d", "dist_3d")
ALGORITHMS = ("hungarian", "greedy")

#: The presets: every constant of the tracker that differs between versions, in one place.
PRESETS: dict[str, dict[str, Any]] = {
    # SPEC §3.1 — 2019 code (July–Aug 2019), the version the paper compared against.
    "2019": {
        "metric": "iou_3d",          # 3-D IoU of BEV polygon intersection × vertical overlap
        "algorithm": "hungarian",    # sklearn linear_assignment on -IoU
        "threshold": 0.1,            # 2019 default (0.01 is the 2020 default, not the 2019 one)
        "min_hits": 3,
        "max_age": 2,
        "ego_compensation": False,   # "There is no ego-motion compensation in 2019"
    },
    # SPEC §3.2 — 2022 refactor, configs/KITTI.yml, Car row (same for pointrcnn and pvrcnn).
    "2022": {
        "metric": "giou_3d",         # GIoU-3D = I/U - (C - U)/C
        "algorithm": "hungarian",
        "threshold": -0.2,
        "min_hits": 3,
        "max_age": 2,
        "ego_compensation": True,    # ego_com: true; positions only, heading and velocity not rotated
    },
}


@dataclass(frozen=True)
class AB3DMOTSettings:
    """Fully resolved constants of one tracker instance (preset values plus overrides)."""

    preset: str
    metric: str
    algorithm: str
    threshold: float
    min_hits: int
    max_age: int
    ego_compensation: bool

    @property
    def affinity_threshold(self) -> float:
        """The threshold on the affinity: a distance threshold is negated (affinity = -distance)."""
        return -self.threshold if self.metric == "dist_3d" else self.threshold


@dataclass
class AB3DMOTParams:
    """Config keys of tracker ``ab3dmot``.

    Every constant defaults to ``None``, meaning "take the preset's value" (:data:`PRESETS`), so
    ``preset=2022 threshold=-0.4`` changes one number and keeps the rest of the 2022 setup.

    Attributes
    ----------
    preset
        ``"2019"`` (the code the paper compared against) or ``"2022"`` (the refactor).
    metric
        ``iou_3d``, ``giou_3d`` or ``dist_3d`` (3-D box-centre distance).
    algorithm
        ``hungarian`` or ``greedy``.
    threshold
        Minimum affinity of an accepted match; for ``dist_3d`` the maximum distance [m].
    min_hits
        Hits before a track is reported (except within the first ``min_hits`` frames).
    max_age
        A track is reported while ``time_since_update < max_age`` and deleted after.
    ego_compensation
        Move predicted track positions by the ego motion from the previous frame.

    The prediction horizon is the evaluation's (``FrameInputs.horizon``, ``eval.prediction_frames``).
    """

    preset: str = param("2019", choices=tuple(PRESETS))
    metric: str | None = param(None, choices=METRICS)
    algorithm: str | None = param(None, choices=ALGORITHMS)
    threshold: float | None = param(None, doc="an affinity (IoU, GIoU) or a distance: any finite number")
    min_hits: int | None = param(None, ge=0, le=1000)
    max_age: int | None = param(None, ge=1, le=1000)
    ego_compensation: bool | None = param(None)

    def __post_init__(self) -> None:
        self.resolve()  # fail when the config is built, not at the first frame

    def resolve(self) -> AB3DMOTSettings:
        """The preset's values with every non-``None`` field overriding, checked."""
        preset = str(self.preset)
        if preset not in PRESETS:
            raise ConfigError(f"ab3dmot: unknown preset {self.preset!r}; presets: {', '.join(PRESETS)}")
        values = dict(PRESETS[preset])
        for f in fields(self):
            if f.name in values and getattr(self, f.name) is not None:
                values[f.name] = getattr(self, f.name)
        if values["metric"] not in METRICS:
            raise ConfigError(f"ab3dmot: unknown metric {values['metric']!r}; metrics: {', '.join(METRICS)}")
        if values["algorithm"] not in ALGORITHMS:
            raise ConfigError(f"ab3dmot: unknown algorithm {values['algorithm']!r}; "
                              f"algorithms: {', '.join(ALGORITHMS)}")
        for name, low in (("min_hits", 0), ("max_age", 1)):
            values[name] = _as_int(values[name], name, low)
        try:
            values["threshold"] = float(values["threshold"])
        except (TypeError, ValueError):
            raise ConfigError(f"ab3dmot: threshold must be a number; got {values['threshold']!r}") from None
        if not isinstance(values["ego_compensation"], bool):
            raise ConfigError(f"ab3dmot: ego_compensation must be true or false; got {values['ego_compensation']!r}")
        return AB3DMOTSettings(
            preset=preset,
            metric=values["metric"],
            algorithm=values["algorithm"],
            threshold=values["threshold"],
            min_hits=values["min_hits"],
            max_age=values["max_age"],
            ego_compensation=values["ego_compensation"],
        )


def _as_int(value: Any, name: str, low: int) -> int:
    """``value`` as an integer >= ``low`` (integral floats accepted), else a one-line ConfigError."""
    if not isinstance(value, bool) and isinstance(value, int | float | np.integer | np.floating) \
            and float(value).is_integer() and value >= low:
        return int(value)
    raise ConfigError(f"ab3dmot: {name} must be an integer >= {low}; got {value!r}")
