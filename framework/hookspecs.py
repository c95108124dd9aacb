"""Hook specifications: the whole contract between PersistBench and its plugins.

A plugin is any module (or object) with functions of these names decorated with
:data:`hookimpl`. Built-ins are declared as entry points in our own ``pyproject.toml`` exactly as
a third-party package would (group ``persistbench``); :mod:`framework.plugins` also registers
them directly so a bare checkout works.

Example, a whole third-party detector plugin::

    from framework.hookspecs import hookimpl
    from framework.plugins import DetectorSpec

    @hookimpl
    def persistbench_detectors():
        return [DetectorSpec(name="lidarnet", factory=LidarNet, params=LidarNetParams,
                             summary="my lidar detector")]

plus ``[project.entry-points.persistbench] lidarnet = "lidarnet_plugin"`` in its pyproject.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pluggy

if TYPE_CHECKING:
    from framework.plugins import DetectorSpec, TrackerSpec

PROJECT = "persistbench"
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@hookspec
def persistbench_detectors() -> list[DetectorSpec]:
    """Return the detectors this plugin provides.

    Each :class:`~framework.plugins.DetectorSpec` names a user-facing, stable ``name`` (what
    ``detector=<name>`` selects), a ``factory`` called with an instance of ``params`` (a dataclass
    giving the schema and defaults of ``detector.*`` config keys), a one-line ``summary`` and the
    ``inputs`` it reads (``frozenset({"lidar"})``, or a function of its params instance returning
    one; :meth:`~framework.plugins.PluginSpec.requires`).
    """


@hookspec
def persistbench_trackers() -> list[TrackerSpec]:
    """Return the trackers this plugin provides (see :func:`persistbench_detectors`)."""
