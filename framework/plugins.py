"""Plugin discovery: a pluggy manager and one name-keyed registry per plugin kind.

Every plugin, built-in or third-party, is found the same way: through the ``persistbench``
entry-point group (the built-ins are the entry points of our own ``pyproject.toml``, the only list
of them). The hook specifications and the spec classes are in :mod:`framework.api`.

An entry point names either a plugin module (one with ``@hookimpl`` functions) or a *plugin package*:
a package without hooks of its own, each of whose modules with hooks is registered under the module's
name (for a subpackage, its ``plugin`` module). Our ``pyproject.toml`` names two packages,
``plugins.detectors`` and ``plugins.trackers``, so adding a built-in detector is one file in
``plugins/detectors/`` (plus, optionally, a YAML in ``conf/detector/``) and no list to edit; a
third-party distribution can ship a package of plugins the same way.

Loading order (as pytest and tox do, DESIGN §3.2):

1. add the hook specifications (:mod:`framework.api`);
2. register the entry points of the ``persistbench`` distribution itself (the built-ins); the
   project must be installed (``pip install -e .``) for them to be found;
3. load the ``persistbench`` entry points of every other installed distribution (third-party
   packages) unless ``autoload=False`` or ``PERSISTBENCH_DISABLE_PLUGIN_AUTOLOAD=1``;
4. register ``extra`` plugin objects (tests);
5. block the names listed in ``PERSISTBENCH_DISABLED_PLUGINS`` (comma separated);
6. ``check_pending()`` so a misspelt hook name fails loudly.

``python -m framework.plugins`` lists every detector, tracker and mode with the plugin that provides it.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import importlib.util
import os
import pkgutil
from collections.abc import Callable
from dataclasses import dataclass, field
from types import ModuleType

import pluggy

from framework import api
from framework.api import DetectorSpec, ModeSpec, PluginSpec, TrackerSpec
from framework.errors import ConfigError

__all__ = ["DISTRIBUTION", "DetectorSpec", "ModeSpec", "PluginSpec", "Registry", "TrackerSpec",
           "build_registry", "builtin_entry_points", "builtin_plugin_modules", "make_plugin_manager",
           "plugin_modules"]

#: The distribution whose ``persistbench`` entry points are the built-ins.
DISTRIBUTION = "persistbench"


def builtin_entry_points() -> list[importlib.metadata.EntryPoint]:
    """Our own ``[project.entry-points.persistbench]``, in pyproject order; a one-line error when not installed."""
    found = [ep for ep in importlib.metadata.entry_points(group=api.PROJECT)
             if ep.dist is not None and ep.dist.name.lower().replace("_", "-") == DISTRIBUTION]
    if not found:
        raise ConfigError(f"no built-in plugins: the {DISTRIBUTION!r} package is not installed in this Python "
                          "(its entry points list them); run `pip install -e .` in the checkout")
    return found


def _has_hooks(module: ModuleType) -> bool:
    """Whether ``module`` defines a ``@hookimpl`` function (pluggy marks them with ``<project>_impl``)."""
    marker = f"{api.PROJECT}_impl"
    return any(hasattr(value, marker) for value in vars(module).values() if callable(value))


def plugin_modules(name: str, loaded: object) -> list[tuple[str, object]]:
    """``(plugin name, plugin object)`` of one entry point ``name`` whose loaded object is ``loaded``.

    A plugin module or object is itself (named after its entry point). A plugin package (a package with no
    hooks of its own) gives each of its modules that has hooks, named after the module, in name order;
    for a subpackage, its ``plugin`` module when there is one. Why: one entry point covers every module of
    the package, so a new module needs no registration of its own.
    """
    if not isinstance(loaded, ModuleType) or not hasattr(loaded, "__path__") or _has_hooks(loaded):
        return [(name, loaded)]
    found = []
    for child in sorted(pkgutil.iter_modules(loaded.__path__), key=lambda c: c.name):
        if child.name.startswith("_"):
            continue
        module_name = f"{loaded.__name__}.{child.name}"
        if child.ispkg:
            if importlib.util.find_spec(f"{module_name}.plugin") is None:
                continue
            module_name += ".plugin"
        module = importlib.import_module(module_name)
        if _has_hooks(module):
            found.append((child.name, module))
    return found


def builtin_plugin_modules() -> list[tuple[str, object]]:
    """Every built-in plugin, ``(name, module)``, expanded from our entry points in pyproject order."""
    return [pair for ep in builtin_entry_points() for pair in plugin_modules(ep.name, ep.load())]


@dataclass
class Registry:
    """Name → spec for each kind, with the plugin each came from."""

    detectors: dict[str, DetectorSpec] = field(default_factory=dict)
    trackers: dict[str, TrackerSpec] = field(default_factory=dict)
    modes: dict[str, ModeSpec] = field(default_factory=dict)
    origin: dict[tuple[str, str], str] = field(default_factory=dict)

    def table(self, kind: str) -> dict:
        """The name → spec table of ``kind`` ("detector", "tracker" or "mode")."""
        return {"detector": self.detectors, "tracker": self.trackers, "mode": self.modes}[kind]

    def get(self, kind: str, name: str) -> PluginSpec | ModeSpec:
        """The spec ``name`` of ``kind`` ("detector"/"tracker"/"mode"), or a one-line error listing the choices."""
        table = self.table(kind)
        if name not in table:
            raise ConfigError(f"unknown {kind} {name!r}; available {kind}s: {', '.join(sorted(table))}")
        return table[name]


def make_plugin_manager(autoload: bool | None = None, extra: list[object] | None = None) -> pluggy.PluginManager:
    """A plugin manager with the specs, the built-ins, third-party entry points (unless disabled) and ``extra``."""
    pm = pluggy.PluginManager(api.PROJECT)
    pm.add_hookspecs(api)
    for name, plugin in builtin_plugin_modules():
        pm.register(plugin, name=name)
    if autoload is None:
        autoload = os.environ.get("PERSISTBENCH_DISABLE_PLUGIN_AUTOLOAD", "") not in ("1", "true", "yes")
    if autoload:
        _load_third_party(pm)
    for plugin in extra or []:
        pm.register(plugin)
    for blocked in filter(None, os.environ.get("PERSISTBENCH_DISABLED_PLUGINS", "").split(",")):
        pm.set_blocked(blocked.strip())
    pm.check_pending()
    return pm


def _load_third_party(pm: pluggy.PluginManager) -> None:
    """Register the ``persistbench`` entry points of every other distribution (packages expanded as above).

    Done here rather than with pluggy's ``load_setuptools_entrypoints`` because that registers an entry
    point's object as it is, so a plugin package would register no hooks.
    """
    for ep in importlib.metadata.entry_points(group=api.PROJECT):
        if ep.dist is not None and ep.dist.name.lower().replace("_", "-") == DISTRIBUTION:
            continue
        if pm.get_plugin(ep.name) is not None or pm.is_blocked(ep.name):
            continue
        for name, plugin in plugin_modules(ep.name, ep.load()):
            if pm.get_plugin(name) is None and not pm.is_blocked(name):
                pm.register(plugin, name=name)
                _DISTRIBUTIONS[name] = f"{ep.dist.name} {ep.dist.version}" if ep.dist is not None else "?"


#: Plugin name → "distribution version" of the third-party plugins registered (for ``python -m framework.plugins``).
_DISTRIBUTIONS: dict[str, str] = {}


def build_registry(pm: pluggy.PluginManager | None = None) -> Registry:
    """Collect every spec from every registered plugin; duplicate names fail naming both plugins.

    The framework's own modes (:data:`framework.modes.FRAMEWORK_MODES`) come first: :mod:`framework.modes`
    is the first built-in entry point (named ``framework``), so a plugin's mode of the same name fails.
    """
    pm = pm or make_plugin_manager()
    registry = Registry()
    for kind, hook in (
        ("detector", pm.hook.persistbench_detectors),
        ("tracker", pm.hook.persistbench_trackers),
        ("mode", pm.hook.persistbench_modes),
    ):
        table = registry.table(kind)
        for impl in hook.get_hookimpls():
            for spec in impl.function() or []:
                if spec.name in table:
                    first = registry.origin[(kind, spec.name)]
                    raise ConfigError(f"{kind} {spec.name!r} is provided by both {first!r} and {impl.plugin_name!r}")
                table[spec.name] = spec
                registry.origin[(kind, spec.name)] = impl.plugin_name
    return registry


def _main(metric_table: Callable[[pluggy.PluginManager], dict] | None = None) -> None:
    """List every detector, tracker, mode and (given ``metric_table``) metric with the plugin providing it."""
    pm = make_plugin_manager()
    registry = build_registry(pm)
    dists = _DISTRIBUTIONS
    for kind in ("detector", "tracker", "mode"):
        for name, spec in sorted(registry.table(kind).items()):
            plugin = registry.origin[(kind, name)]
            print(f"{kind:9s} {name:14s} {spec.summary}  [{plugin}; {dists.get(plugin, 'built-in')}]")
    for name, spec in (metric_table(pm) if metric_table else {}).items():
        print(f"{'metric':9s} {name:14s} {spec.summary}  [keys: {', '.join(spec.keys)}]")


if __name__ == "__main__":
    # Imported here, not at the top: the metrics' module discovers plugins itself, so a module-level import
    # would close a cycle (this block runs in ``__main__`` only).
    from framework.evaluation.metrics.registry import metric_registry

    _main(metric_registry)
