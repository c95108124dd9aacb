"""Plugin discovery: a pluggy manager and one name-keyed registry per plugin kind.

Every plugin, built-in or third-party, is found the same way: through the ``persistbench``
entry-point group (the built-ins are the entry points of our own ``pyproject.toml``, the only list
of them). The hook specifications and the spec classes are in :mod:`framework.api`.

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

import importlib.metadata
import os
from dataclasses import dataclass, field

import pluggy

from framework import api
from framework.api import DetectorSpec, ModeSpec, PluginSpec, TrackerSpec
from framework.errors import ConfigError
from framework.modes import FRAMEWORK_MODES

__all__ = ["DISTRIBUTION", "DetectorSpec", "ModeSpec", "PluginSpec", "Registry", "TrackerSpec",
           "build_registry", "builtin_entry_points", "make_plugin_manager"]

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
    for ep in builtin_entry_points():
        pm.register(ep.load(), name=ep.name)
    if autoload is None:
        autoload = os.environ.get("PERSISTBENCH_DISABLE_PLUGIN_AUTOLOAD", "") not in ("1", "true", "yes")
    if autoload:  # skips the built-ins, already registered under their entry-point names
        pm.load_setuptools_entrypoints(api.PROJECT)
    for plugin in extra or []:
        pm.register(plugin)
    for blocked in filter(None, os.environ.get("PERSISTBENCH_DISABLED_PLUGINS", "").split(",")):
        pm.set_blocked(blocked.strip())
    pm.check_pending()
    return pm


def build_registry(pm: pluggy.PluginManager | None = None) -> Registry:
    """Collect every spec from every registered plugin; duplicate names fail naming both plugins.

    The framework's own modes (:data:`framework.modes.FRAMEWORK_MODES`) come first; plugins add theirs
    through ``persistbench_modes``.
    """
    pm = pm or make_plugin_manager()
    registry = Registry()
    for spec in FRAMEWORK_MODES:
        registry.modes[spec.name] = spec
        registry.origin[("mode", spec.name)] = "framework"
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


def _main() -> None:
    pm = make_plugin_manager()
    registry = build_registry(pm)
    dists = {name: f"{dist.project_name} {dist.version}" for name, dist in
             ((pm.get_name(p), d) for p, d in pm.list_plugin_distinfo())}
    for kind in ("detector", "tracker", "mode"):
        for name, spec in sorted(registry.table(kind).items()):
            plugin = registry.origin[(kind, name)]
            print(f"{kind:9s} {name:14s} {spec.summary}  [{plugin}; {dists.get(plugin, 'built-in')}]")


if __name__ == "__main__":
    _main()
