"""Hydra glue: plugin schemas in the ConfigStore, resolvers, and config → :class:`RunSettings`.

Config groups map to *registry names*, not import paths (DESIGN §3.3): ``detector=pointrcnn`` picks
``conf/detector/pointrcnn.yaml`` whose defaults list starts with ``/schema/detector/pointrcnn@_here_``,
the plugin's params dataclass stored here, so YAML keys are type-checked (``detector.max_x=abc``
fails with "could not be converted", ``detector.max_xx=1`` with "not in struct"). A plugin with
no YAML file (the usual third-party case) gets a ``detector/<name>`` option stored directly, so it
shows in Hydra's list of options and can be swept like a built-in.
"""

from __future__ import annotations

import dataclasses
import os
import re
import typing
from pathlib import Path
from typing import Any

import yaml
from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

import framework
from framework.api import PluginSpec
from framework.errors import ConfigError
from framework.evaluation.prepare import EvalParams
from framework.plugins import Registry
from framework.runner import RunSettings

REPO_ROOT = Path(framework.__file__).resolve().parents[1]
CONF_DIR = REPO_ROOT / "conf"
#: Overrides that choose *what* runs, not a variant of it (they are already in the directory name).
_NOT_VARIANT = re.compile(r"^(\+?experiment=|\+?row=|detector=|tracker=|mode=|force=|hydra[./]|dataset\.root=|"
                          r"detector\.path=|dataset\.lidar_cache=|results_dir=|progress=|debug=|\+?tune\.)")


def _schema_of(params: type, name: str | None = None) -> type:
    """A mutable copy of ``params`` for OmegaConf (frozen dataclasses become read-only nodes,
    tuples become lists), plus the ``name`` key every plugin config carries."""
    hints = typing.get_type_hints(params)
    fields = [] if name is None else [("name", str, dataclasses.field(default=name))]
    for f in dataclasses.fields(params):
        kind = hints[f.name]
        if typing.get_origin(kind) is tuple:
            kind = list[typing.get_args(kind)[0]]
        if f.default is not dataclasses.MISSING:
            default = f.default
            if isinstance(default, tuple):
                default = dataclasses.field(default_factory=lambda d=default: list(d))
            else:
                default = dataclasses.field(default=default)
        else:
            default = dataclasses.field(default_factory=f.default_factory)
        fields.append((f.name, kind, default))
    return dataclasses.make_dataclass(f"{params.__name__}Schema", fields)


def _schema(spec: PluginSpec) -> type:
    return _schema_of(spec.params, spec.name)


def register_configs(registry: Registry) -> None:
    """Store every plugin's schema (and an option for plugins without YAML) in Hydra's ConfigStore."""
    store = ConfigStore.instance()
    store.store(group="schema", name="eval", node=_schema_of(EvalParams))
    for kind, table in (("detector", registry.detectors), ("tracker", registry.trackers)):
        for name, spec in table.items():
            schema = _schema(spec)
            store.store(group=f"schema/{kind}", name=name, node=schema)
            if not (CONF_DIR / kind / f"{name}.yaml").is_file():
                store.store(group=kind, name=name, node=schema)
    register_variant_resolver(registry)


def _parse_value(text: str) -> Any:
    """An override's value as YAML would read it (``True``/``true`` → True, ``0.15`` → 0.15)."""
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def _format_value(value: Any) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    return str(value)


def variant_name(task_overrides: list[str], defaults: dict[str, dict[str, Any]] | None = None) -> str:
    """The run's variant: overrides that change a tracker/detector/dataset value, sorted.

    The ``tracker.`` prefix is dropped and values are normalised (``True`` → ``true``); an override
    that sets a plugin key to its default is not a variant, so ``tracker.genuity=true`` and no
    override name the same run. ``python run.py tracker=pdfmht tracker.genuity=false`` →
    ``genuity=false``: the directory ``results/runs/pointrcnn/pdfmht-genuity=false`` and the key of
    the paper's row. ``defaults`` maps "tracker"/"detector" to the chosen plugin's default values.
    """
    kept = []
    for override in task_overrides:
        if _NOT_VARIANT.match(override) or "=" not in override:
            continue
        key, _, text = override.partition("=")
        value = _parse_value(text)
        kind, _, field_name = key.partition(".")
        if defaults and kind in defaults and field_name in defaults[kind]:
            default = defaults[kind][field_name]
            if value == default or (isinstance(default, list) and list(value or []) == default):
                continue
        kept.append(f"{key.removeprefix('tracker.')}={_format_value(value)}")
    return ",".join(sorted(kept)).replace("/", "_")


def run_overrides(task_overrides: list[str], row_overrides: list[str] | None = None) -> list[str]:
    """The overrides that define a run: the command line's plus those of its paper-table row.

    A row (``conf/row/<name>.yaml``, selected by ``+row=<name>``) sets its values in YAML and lists
    the same settings as command-line overrides in ``row.overrides``, so a row run and the equivalent
    command line share one directory, one variant name and one cache entry
    (``tests/cli/test_experiments.py`` checks that both compose to the same config).
    """
    return list(task_overrides) + list(row_overrides or [])


def config_hash(cfg: DictConfig) -> str:
    """sha256 of what determines a run's numbers: detector, tracker, dataset, eval and seed (resolved).

    Progress bars, the results folder, the lidar cache folder, ``force`` and Hydra's own settings are
    left out, so a rerun
    of the same experiment from another folder or with another launcher finds its cached result.
    """
    import hashlib
    import json

    keep = {key: _plain(cfg[key]) for key in ("detector", "tracker", "dataset", "eval", "seed") if key in cfg}
    if isinstance(keep.get("dataset"), dict):  # where simulated sweeps are cached changes no number
        keep["dataset"].pop("lidar_cache", None)
    calibration = keep.get("tracker", {}).get("calibration") if isinstance(keep.get("tracker"), dict) else None
    if calibration and Path(calibration).is_file():  # a refitted file is a new run, whatever its name
        keep["calibration_sha256"] = hashlib.sha256(Path(calibration).read_bytes()).hexdigest()
    return hashlib.sha256(json.dumps(keep, sort_keys=True, default=str).encode()).hexdigest()


def plugin_defaults(registry: Registry, detector: str, tracker: str) -> dict[str, dict[str, Any]]:
    """Default config values of the chosen detector and tracker."""
    out: dict[str, dict[str, Any]] = {"dataset": _dataset_defaults()}
    for kind, name, table in (("detector", detector, registry.detectors), ("tracker", tracker, registry.trackers)):
        if name in table:
            out[kind] = dataclasses.asdict(table[name].params())
    return out


def _dataset_defaults() -> dict[str, Any]:
    """``scenes`` and ``lidar`` of ``conf/dataset/kitti.yaml``: ``dataset.scenes=paper`` names the same run as no
    override (the paper table's grid sweeps ``dataset.scenes: paper,train``)."""
    try:
        values = yaml.safe_load((CONF_DIR / "dataset" / "kitti.yaml").read_text()) or {}
    except (OSError, yaml.YAMLError):
        return {}
    return {key: values[key] for key in ("scenes", "lidar") if key in values}


def _register_resolvers() -> None:
    if not OmegaConf.has_resolver("pb_data"):
        OmegaConf.register_new_resolver("pb_data", lambda name: str(REPO_ROOT / "data" / name))


def input_paths(cfg: DictConfig, registry: Registry) -> dict[str, str]:
    """``key → path`` of every path-valued setting of the run (dataset root, the plugins' path keys)."""
    from framework.validation import path_keys

    paths = {"dataset.root": str(cfg.dataset.root)}
    for kind, table in (("detector", registry.detectors), ("tracker", registry.trackers)):
        spec = table.get(str(OmegaConf.select(cfg, f"{kind}.name", default="")))
        if spec is None:
            continue
        for key in path_keys(spec.params):
            value = OmegaConf.select(cfg, f"{kind}.{key}", default=None)
            if isinstance(value, str) and value:
                paths[f"{kind}.{key}"] = value
    return paths


def run_variant(cfg: DictConfig, task_overrides: list[str], row_overrides: list[str] | None,
                registry: Registry) -> str:
    """The run's variant: :func:`variant_name` of its overrides, plus ``inputs=<digest>`` when any path
    setting points outside the embedded data, so runs on different inputs never share a directory."""
    from framework.identity import input_token

    detector = str(OmegaConf.select(cfg, "detector.name", default=""))
    tracker = str(OmegaConf.select(cfg, "tracker.name", default=""))
    name = variant_name(run_overrides(task_overrides, row_overrides), plugin_defaults(registry, detector, tracker))
    token = input_token(input_paths(cfg, registry))
    if token:
        name = f"{name},inputs={token}" if name else f"inputs={token}"
    return name


def check_results_dir(value: Any) -> str:
    """``results_dir`` must name a usable directory (not empty, not a file): one line otherwise."""
    text = "" if value is None else str(value)
    if not text.strip():
        raise ConfigError(f"results_dir={value!r}: expected a directory path (an empty value would write to /runs)")
    path = Path(text).expanduser()
    if path.exists() and not path.is_dir():
        raise ConfigError(f"results_dir={text}: expected a directory, found a file")
    for parent in (path, *path.parents):
        if parent.exists():
            if not parent.is_dir():
                raise ConfigError(f"results_dir={text}: {parent} is a file, not a directory")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise ConfigError(f"results_dir={text}: {parent} is not writable")
            break
    return text


def register_variant_resolver(registry: Registry) -> None:
    """``${pb_suffix:overrides,detector,tracker,row}`` → ``-<variant>`` or "" for the run directory.

    It also checks ``results_dir`` (Hydra creates the run directory from it before any of our code
    runs, so this resolver is the first place that can refuse an empty or unusable one).
    """
    def suffix(overrides: list[str], detector: str, tracker: str, row_overrides: list[str] | None = None, *,
               _root_: DictConfig) -> str:
        check_results_dir(OmegaConf.select(_root_, "results_dir", default=None))
        name = run_variant(_root_, overrides, row_overrides, registry)
        return f"-{name}" if name else ""

    OmegaConf.register_new_resolver("pb_suffix", suffix, replace=True)


_register_resolvers()


def _plain(node: Any) -> Any:
    return OmegaConf.to_container(node, resolve=True) if isinstance(node, DictConfig) else node


def settings_from_config(cfg: DictConfig, output_dir: Path, variant: str) -> RunSettings:
    """Turn the composed config into the runner's settings."""
    seed = cfg.seed
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
        raise ConfigError(f"seed={seed!r}: expected an integer in [0, 2^63) (numpy's SeedSequence takes no "
                          "negative seed)")
    for key in ("root", "lidar_cache"):
        value = cfg.dataset.get(key)
        if not isinstance(value, str) or (key == "root" and not value.strip()):
            if key == "lidar_cache" and value is None:
                continue
            raise ConfigError(f"dataset.{key}={value!r}: expected a folder path")
    eval_values = _plain(cfg.eval)
    eval_values["scored_classes"] = tuple(eval_values.get("scored_classes", ("Car",)))
    return RunSettings(
        detector=_plain(cfg.detector),
        tracker=_plain(cfg.tracker),
        dataset_root=Path(cfg.dataset.root),
        scenes=_plain(cfg.dataset.scenes),
        eval=EvalParams(**eval_values),
        output_dir=output_dir,
        variant=variant,
        seed=seed,
        prediction_frames=int(cfg.eval.prediction_frames),
        progress=bool(cfg.progress),
        lidar=str(cfg.dataset.get("lidar", "auto")),
        lidar_cache=Path(cfg.dataset.lidar_cache) if cfg.dataset.get("lidar_cache") else None,
        config_hash=config_hash(cfg),
        row=str(OmegaConf.select(cfg, "row.name", default="") or ""),
    )
