"""Plugin discovery: a pluggy manager and one name-keyed registry per plugin kind.

Loading order (as pytest and tox do, DESIGN §3.2):

1. add the hook specifications;
2. register the built-in plugin modules directly, so a bare checkout and the tests need no
   entry-point metadata;
3. load ``persistbench`` entry points of installed distributions (third-party packages, and our
   own built-ins, which pluggy skips because they are already registered) unless
   ``PERSISTBENCH_DISABLE_PLUGIN_AUTOLOAD=1``;
4. block the names listed in ``PERSISTBENCH_DISABLED_PLUGINS`` (comma separated);
5. ``check_pending()`` so a misspelt hook name fails loudly.

``python -m framework.plugins`` lists every detector and tracker with the plugin that provides it.
"""

from __future__ import annotations

import dataclasses
import importlib
import os
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import pluggy

from framework import hookspecs
from framework.errors import ConfigError
from framework.validation import validate_plugin_config

#: Modules registered before entry points are loaded (names equal their entry-point names).
BUILTIN_PLUGINS = {
    "pointrcnn": "plugins.detectors.pointrcnn",
    "voxeljones": "plugins.detectors.voxeljones.plugin",
    "mono3d": "plugins.detectors.mono3d.plugin",
    "monogrnet": "plugins.detectors.monogrnet",
    "sparse_lidar": "plugins.detectors.sparse_lidar.plugin",
    "fusion": "plugins.detectors.fusion",
    "ab3dmot": "plugins.trackers.ab3dmot",
    "none": "plugins.trackers.no_tracking",
    "pdfmht": "plugins.trackers.pdfmht.plugin",
}


@dataclass(frozen=True)
class PluginSpec:
    """A named, documented factory of detectors or trackers.

    Attributes
    ----------
    name
        User-facing and stable: ``detector=<name>`` / ``tracker=<name>``.
    factory
        Called with one ``params`` instance; returns the detector or tracker.
    params
        A dataclass type: the schema and defaults of the plugin's config keys.
    summary
        One line for listings and error messages.
    inputs
        The inputs the plugin reads besides labels, calibration and ego poses (today only
        ``"lidar"``, the sweeps): a fixed set, or a function of the plugin's ``params`` instance
        for a plugin whose needs depend on its settings (PDFMHT reads lidar only with
        ``visibility=lidar``). Ask with :meth:`requires`.
    """

    name: str
    factory: Callable[[Any], Any]
    params: type
    summary: str = ""
    inputs: frozenset[str] | Callable[[Any], Iterable[str]] = field(default_factory=frozenset)

    def __post_init__(self) -> None:
        if not dataclasses.is_dataclass(self.params):
            raise ConfigError(f"plugin {self.name!r}: params must be a dataclass type, got {self.params!r}")

    def make_params(self, values: Mapping[str, Any]) -> Any:
        """An instance of :attr:`params` from config values (keys it has no field for, e.g. ``name``, are left out)."""
        known = {f.name for f in dataclasses.fields(self.params)}
        return self.params(**{k: v for k, v in values.items() if k in known})

    def requires(self, params: Any) -> frozenset[str]:
        """The inputs (e.g. ``{"lidar"}``) the plugin needs when built with ``params``.

        Why the plugin answers and not the runner: only the plugin knows which of its settings
        read which input, so the runner asks every plugin of a run (:func:`framework.runner.needs_lidar`)
        instead of knowing plugin keys. ``params`` is an instance of :attr:`params`
        (:meth:`make_params` makes one from config values).
        """
        return frozenset(self.inputs(params) if callable(self.inputs) else self.inputs)

    def build(self, values: dict[str, Any]) -> Any:
        """Build the plugin from config values (unknown keys and values outside a declared range fail in one line)."""
        known = {f.name for f in dataclasses.fields(self.params)}
        unknown = sorted(set(values) - known - {"name"})
        if unknown:
            raise ConfigError(f"{self.name}: unknown config key(s) {unknown}; known: {sorted(known)}")
        validate_plugin_config(self, values, "detector" if isinstance(self, DetectorSpec) else "tracker")
        return self.factory(self.make_params(values))


class DetectorSpec(PluginSpec):
    """A detector plugin (see :class:`PluginSpec`)."""


class TrackerSpec(PluginSpec):
    """A tracker plugin (see :class:`PluginSpec`)."""


@dataclass
class Registry:
    """Name → spec for each kind, with the plugin each came from."""

    detectors: dict[str, DetectorSpec] = field(default_factory=dict)
    trackers: dict[str, TrackerSpec] = field(default_factory=dict)
    origin: dict[tuple[str, str], str] = field(default_factory=dict)

    def get(self, kind: str, name: str) -> PluginSpec:
        """The spec ``name`` of ``kind`` ("detector"/"tracker"), or a one-line error listing the choices."""
        table = self.detectors if kind == "detector" else self.trackers
        if name not in table:
            raise ConfigError(f"unknown {kind} {name!r}; available {kind}s: {', '.join(sorted(table))}")
        return table[name]


def make_plugin_manager(autoload: bool | None = None, extra: list[object] | None = None) -> pluggy.PluginManager:
    """A plugin manager with the specs, the built-ins, entry points (unless disabled) and ``extra``."""
    pm = pluggy.PluginManager(hookspecs.PROJECT)
    pm.add_hookspecs(hookspecs)
    for name, module in BUILTIN_PLUGINS.items():
        pm.register(importlib.import_module(module), name=name)
    if autoload is None:
        autoload = os.environ.get("PERSISTBENCH_DISABLE_PLUGIN_AUTOLOAD", "") not in ("1", "true", "yes")
    if autoload:
        pm.load_setuptools_entrypoints(hookspecs.PROJECT)
    for plugin in extra or []:
        pm.register(plugin)
    for blocked in filter(None, os.environ.get("PERSISTBENCH_DISABLED_PLUGINS", "").split(",")):
        pm.set_blocked(blocked.strip())
    pm.check_pending()
    return pm


def build_registry(pm: pluggy.PluginManager | None = None) -> Registry:
    """Collect every spec from every registered plugin; duplicate names fail naming both plugins."""
    pm = pm or make_plugin_manager()
    registry = Registry()
    for kind, hook, table in (
        ("detector", pm.hook.persistbench_detectors, registry.detectors),
        ("tracker", pm.hook.persistbench_trackers, registry.trackers),
    ):
        for impl in hook.get_hookimpls():
            for spec in impl.function() or []:
                if spec.name in table:
                    first = registry.origin[(kind, spec.name)]
                    raise ConfigError(f"{kind} {spec.name!r} is provided by both {first!r} and {impl.plugin_name!r}")
                table[spec.name] = spec
                registry.origin[(kind, spec.name)] = impl.plugin_name
    return registry


def _main() -> None:
    pm = make_plugin_manager()
    registry = build_registry(pm)
    dists = {name: f"{dist.project_name} {dist.version}" for name, dist in
             ((pm.get_name(p), d) for p, d in pm.list_plugin_distinfo())}
    for kind, table in (("detector", registry.detectors), ("tracker", registry.trackers)):
        for name, spec in sorted(table.items()):
            plugin = registry.origin[(kind, name)]
            print(f"{kind:9s} {name:14s} {spec.summary}  [{plugin}; {dists.get(plugin, 'built-in')}]")


if __name__ == "__main__":
    _main()
