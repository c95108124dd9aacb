"""Hydra glue: plugin schemas in the ConfigStore, resolvers, and config → :class:`RunSettings`.

Config groups map to *registry names*, not import paths (DESIGN §3.3): ``detector=pointrcnn`` picks
``conf/detector/pointrcnn.yaml`` whose defaults list starts with ``/schema/detector/pointrcnn@_here_``,
the plugin's params dataclass stored here, so YAML keys are type-checked (``detector.max_x=abc``
fails with "could not be converted", ``detector.max_xx=1`` with "not in struct"). A plugin with
no YAML file (the usual third-party case) gets a ``detector/<name>`` option stored directly, so it
shows in Hydra's list of options and can be swept like a built-in.

The run directory ``results/runs/<detector>/<tracker>[-<variant>]`` is named from the composed config
alone (:func:`run_variant`, through the ``pb_suffix`` resolver of ``conf/config.yaml``): the variant is
every value that differs from its default (:func:`baseline`), so a row file (``+row=<name>``) and the
command line that sets the same values name the same run, and no override string is parsed.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import os
import typing
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml
from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, ListConfig, OmegaConf

import framework
from framework.api import PluginSpec
from framework.errors import ConfigError
from framework.evaluation.prepare import EvalParams
from framework.plugins import Registry

if TYPE_CHECKING:  # the runner imports the evaluation and the plots (matplotlib): only a run needs them
    from framework.runner import RunSettings

REPO_ROOT = Path(framework.__file__).resolve().parents[1]
CONF_DIR = REPO_ROOT / "conf"
#: Keys of the composed config that choose *what* runs or *where* its inputs are, never a variant of it
#: (the plugin names are in the directory already; paths are named by the ``inputs=<digest>`` token).
_NOT_VARIANT = frozenset({"detector.name", "tracker.name", "detector.path", "dataset.root", "dataset.lidar_cache",
                          "dataset.detection_cache"})
#: The parts of the composed config whose values make a variant: the config groups, then the top-level seed.
VARIANT_GROUPS = ("dataset", "detector", "tracker", "eval")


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


def format_value(value: Any) -> str:
    """A value as the variant shows it: ``true``/``false``, ``0`` for an integral float (a cutoff row's
    ``no_genuity_min_probability: 0`` reads 0.0 through its float schema), lists as Python prints them."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float) and value.is_integer():
        return str(int(value))
    return str(value)


def _leaves(node: Any, prefix: str) -> dict[str, Any]:
    """``{"a": {"b": 1}}`` → ``{"<prefix>.a.b": 1}``: dicts are walked, lists and scalars are leaves."""
    if not isinstance(node, dict):
        return {prefix: node}
    out: dict[str, Any] = {}
    for key, value in node.items():
        out.update(_leaves(value, f"{prefix}.{key}"))
    return out


def _flat(tree: dict[str, Any]) -> dict[str, Any]:
    """``{"tracker": {"genuity": False}, "seed": 0}`` → ``{"tracker.genuity": False, "seed": 0}``."""
    out: dict[str, Any] = {}
    for group, node in tree.items():
        out.update(_leaves(node, group))
    return out


def merge_values(base: dict, extra: Any) -> dict:
    """``extra`` (a YAML mapping) written over ``base``, recursively (keys new to ``base`` go last, in order)."""
    out = dict(base)
    for key, value in (extra or {}).items() if isinstance(extra, dict) else ():
        nested = isinstance(out.get(key), dict) and isinstance(value, dict)
        out[key] = merge_values(out[key], value) if nested else value
    return out


def _yaml_of(path: Path) -> dict:
    """A config file's values without its defaults list (``{}`` for a missing file).

    A fresh copy of a parse cached by the file's size and modification time: the paper table asks for the
    baselines of 27 rows, each reading the same few files (an edited file is parsed again).
    """
    try:
        stat = path.stat()
    except OSError:
        return {}
    if not path.is_file():
        return {}
    return copy.deepcopy(_parsed_yaml(path, stat.st_mtime_ns, stat.st_size))


@functools.lru_cache(maxsize=256)
def _parsed_yaml(path: Path, mtime_ns: int, size: int) -> dict:
    values = yaml.safe_load(path.read_text()) or {}
    values.pop("defaults", None)
    return values


@functools.lru_cache(maxsize=128)
def _schema_values(params: type, name: str | None = None) -> dict:
    """:func:`_schema_of`'s defaults as plain values (OmegaConf's structured configs are slow to build)."""
    return OmegaConf.to_container(OmegaConf.structured(_schema_of(params, name)))


def overrides_of(settings: dict[str, Any], base: dict[str, Any]) -> list[str]:
    """``settings`` (nested values, as a row file sets them) as command-line overrides, in file order:
    ``tracker.genuity=false``, and ``+key=value`` for a key ``base`` (:func:`baseline`) does not have."""
    have = _flat(base)
    return [f"{'' if key in have else '+'}{key}={format_value(value)}" for key, value in _flat(settings).items()]


def baseline(registry: Registry, detector: str, tracker: str, choices: dict[str, str] | None = None) -> dict:
    """What a run of ``detector`` and ``tracker`` is when nothing is set: each plugin's params dataclass (its
    schema) with its ``conf/<kind>/<name>.yaml`` over it, ``conf/dataset``/``conf/eval`` likewise, the seed of
    ``conf/config.yaml``, and the values the chosen experiment sets outright (``+experiment=real_vs_sim``
    runs scene 0 and names no variant for it). A value that differs from this is the run's variant."""
    choices = choices or {}
    top = _yaml_of(CONF_DIR / "config.yaml")
    out: dict[str, Any] = {"seed": top.get("seed", 0)}
    for kind, name, table in (("detector", detector, registry.detectors), ("tracker", tracker, registry.trackers)):
        schema = copy.deepcopy(_schema_values(table[name].params, table[name].name)) if name in table else {}
        out[kind] = merge_values(schema, _yaml_of(CONF_DIR / kind / f"{name}.yaml"))
    out["eval"] = merge_values(copy.deepcopy(_schema_values(EvalParams)),
                         _yaml_of(CONF_DIR / "eval" / f"{choices.get('eval', 'paper')}.yaml"))
    out["dataset"] = _yaml_of(CONF_DIR / "dataset" / f"{choices.get('dataset', 'kitti')}.yaml")
    experiment = choices.get("experiment")
    if experiment:
        values = _yaml_of(CONF_DIR / "experiment" / f"{experiment}.yaml")
        out = merge_values(out, {key: values[key] for key in (*VARIANT_GROUPS, "seed") if key in values})
    return out


def variant_name(actual: dict[str, Any], base: dict[str, Any], resolve: Callable[[str], Any] | None = None) -> str:
    """The run's variant: every value of ``actual`` (the composed config's groups, unresolved) that differs
    from ``base`` (:func:`baseline`), as ``key=value``, sorted, joined by commas.

    The ``tracker.`` prefix is dropped; a key the baseline does not have is written as Hydra adds it,
    ``+detector.camera_params.min_probability=0.65``; a value equal to its default is no variant, so
    ``tracker.genuity=true`` and nothing name the same run. ``python run.py tracker=pdfmht
    tracker.genuity=false`` → ``genuity=false``: the directory ``results/runs/pointrcnn/pdfmht-genuity=false``
    and the key of the paper's row. ``resolve(key)`` gives the resolved value of a changed key (default: as is).
    """
    want, have = _flat(actual), _flat(base)
    kept = []
    for key, value in want.items():
        if key in _NOT_VARIANT or (key in have and value == have[key]):
            continue
        shown = resolve(key) if resolve is not None else value
        if isinstance(shown, (DictConfig, ListConfig)):
            shown = OmegaConf.to_container(shown, resolve=True)
        name = f"+{key}" if key not in have else key.removeprefix("tracker.")
        kept.append(f"{name}={format_value(shown)}")
    return ",".join(sorted(kept)).replace("/", "_")


def config_hash(cfg: DictConfig) -> str:
    """sha256 of what determines a run's numbers: detector, tracker, dataset, eval and seed (resolved).

    Progress bars, the results folder, the lidar cache folder, ``force`` and Hydra's own settings are
    left out, so a rerun
    of the same experiment from another folder or with another launcher finds its cached result.
    """
    import hashlib
    import json

    keep = {key: _plain(cfg[key]) for key in ("detector", "tracker", "dataset", "eval", "seed") if key in cfg}
    if isinstance(keep.get("dataset"), dict):  # where sweeps and detections are cached changes no number
        keep["dataset"].pop("lidar_cache", None)
        keep["dataset"].pop("detection_cache", None)
    calibration = keep.get("tracker", {}).get("calibration") if isinstance(keep.get("tracker"), dict) else None
    if calibration and Path(calibration).is_file():  # a refitted file is a new run, whatever its name
        keep["calibration_sha256"] = hashlib.sha256(Path(calibration).read_bytes()).hexdigest()
    return hashlib.sha256(json.dumps(keep, sort_keys=True, default=str).encode()).hexdigest()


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


def run_variant(cfg: DictConfig, registry: Registry) -> str:
    """The run's variant: :func:`variant_name` of its composed config, plus ``inputs=<digest>`` when any path
    setting points outside the embedded data, so runs on different inputs never share a directory."""
    from framework.identity import input_token

    actual = {key: OmegaConf.to_container(cfg[key], resolve=False) if isinstance(cfg.get(key), DictConfig)
              else cfg.get(key) for key in (*VARIANT_GROUPS, "seed") if key in cfg}
    detector = str(OmegaConf.select(cfg, "detector.name", default=""))
    tracker = str(OmegaConf.select(cfg, "tracker.name", default=""))
    base = baseline(registry, detector, tracker, _choices(cfg))
    name = variant_name(actual, base, lambda key: OmegaConf.select(cfg, key))
    token = input_token(input_paths(cfg, registry))
    if token:
        name = f"{name},inputs={token}" if name else f"inputs={token}"
    return name


def _choices(cfg: DictConfig) -> dict[str, str]:
    """Hydra's chosen option of every config group (``hydra.runtime.choices``): in the config while Hydra
    names the run directory, in :class:`HydraConfig` inside the job; empty outside Hydra."""
    choices = OmegaConf.select(cfg, "hydra.runtime.choices", default=None)
    if choices is None:
        from hydra.core.hydra_config import HydraConfig

        choices = HydraConfig.get().runtime.choices if HydraConfig.initialized() else {}
    return {str(k): str(v) for k, v in dict(choices).items() if v is not None}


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
    """``${pb_suffix:}`` → ``-<variant>`` or "" for the run directory (:func:`run_variant` of the root config).

    It also checks ``results_dir`` (Hydra creates the run directory from it before any of our code
    runs, so this resolver is the first place that can refuse an empty or unusable one).
    """
    def suffix(*_: Any, _root_: DictConfig) -> str:
        check_results_dir(OmegaConf.select(_root_, "results_dir", default=None))
        name = run_variant(_root_, registry)
        return f"-{name}" if name else ""

    OmegaConf.register_new_resolver("pb_suffix", suffix, replace=True)


_register_resolvers()


def _plain(node: Any) -> Any:
    return OmegaConf.to_container(node, resolve=True) if isinstance(node, DictConfig) else node


def settings_from_config(cfg: DictConfig, output_dir: Path, variant: str) -> RunSettings:
    """Turn the composed config into the runner's settings."""
    from framework.runner import RunSettings  # here: `run.py --help` and the other modes need no runner

    seed = cfg.seed
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
        raise ConfigError(f"seed={seed!r}: expected an integer in [0, 2^63) (numpy's SeedSequence takes no "
                          "negative seed)")
    for key in ("root", "lidar_cache", "detection_cache"):
        value = cfg.dataset.get(key)
        if not isinstance(value, str) or (key == "root" and not value.strip()):
            if key != "root" and value is None:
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
        detection_cache=Path(cfg.dataset.detection_cache) if cfg.dataset.get("detection_cache") else None,
        config_hash=config_hash(cfg),
        row=str(OmegaConf.select(cfg, "row.name", default="") or ""),
    )
