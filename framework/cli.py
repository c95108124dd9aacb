"""The ``persistbench`` command and ``python run.py``: one entry point, :func:`cli` (the modes: ``run.py``'s docstring).

Why a module of the package and not only ``run.py``: a console script (``[project.scripts]`` in
pyproject.toml) must name an importable function, and ``run.py`` at the checkout's root is not part of
the installed packages. Both commands run this code, so they behave identically; the config directory
is found from the package (:data:`framework.config.CONF_DIR`), not from the working directory, and
results go to ``results_dir`` (default ``results``), relative to the directory the command is run in.
"""


from __future__ import annotations

import dataclasses
import errno
import logging
import os
import sys
import traceback
from pathlib import Path

import hydra
import yaml
from hydra.core.hydra_config import HydraConfig
from hydra.errors import ConfigCompositionException, MissingConfigException
from hydra.types import RunMode
from omegaconf import DictConfig
from omegaconf.errors import OmegaConfBaseException

from framework.api import ModeContext
from framework.config import CONF_DIR, register_configs
from framework.errors import PersistBenchError
from framework.plugins import build_registry

log = logging.getLogger("persistbench")


def _check_plugin_choice(argv: list[str], registry) -> None:
    """Fail early, in one line, on ``detector=typo`` (Hydra's own message is a multi-line listing)."""
    for arg in argv:
        for kind, table in (("detector", registry.detectors), ("tracker", registry.trackers)):
            if arg.startswith(f"{kind}="):
                for name in arg.split("=", 1)[1].split(","):
                    if name and name not in table:
                        print(f"error: unknown {kind} {name!r}; available {kind}s: {', '.join(sorted(table))}",
                              file=sys.stderr)
                        sys.exit(2)


try:
    REGISTRY = build_registry()
except PersistBenchError as _error:  # e.g. a checkout that was never installed (`pip install -e .`)
    print(f"error: {_error}", file=sys.stderr)
    sys.exit(2)
register_configs(REGISTRY)


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="config")
def main(cfg: DictConfig) -> None:
    """Hydra entry point (one job of a run or a multirun)."""
    hc = HydraConfig.get()
    try:
        spec = REGISTRY.get("mode", str(cfg.mode))  # unknown: one line listing the available modes
        status = spec.run(cfg, ModeContext(REGISTRY, tuple(hc.overrides.task), Path(hc.runtime.output_dir)))
        if status is not None:
            sys.exit(status)
    except (PersistBenchError, OSError) as error:
        message = str(error) if isinstance(error, PersistBenchError) else _os_error_line(error)
        if hc.mode != RunMode.MULTIRUN:
            if cfg.get("debug", False):
                raise
            print(f"error: {message}", file=sys.stderr)
            sys.exit(2)
        _record_failure(Path(hc.runtime.output_dir), message, None)
    except Exception as error:  # in a grid, one run's bug must not stop the others
        if hc.mode != RunMode.MULTIRUN:
            raise
        _record_failure(Path(hc.runtime.output_dir), f"{type(error).__name__}: {error}", traceback.format_exc())


def _record_failure(output_dir: Path, message: str, trace: str | None) -> None:
    """A failed run of a multirun: the error goes to its log and ``failed.json``; the grid goes on.

    The other runs' results are untouched (each run writes only its own directory, atomically), and
    :class:`framework.experiments.MultirunReport` lists every failure when the grid ends and makes
    the command exit 1.
    """
    log.error("run failed: %s%s", message, f"\n{trace}" if trace else "")
    print(f"error: {message} (run {output_dir}; the grid continues)", file=sys.stderr)
    from framework.experiments import grid_id
    from framework.io import atomic_write_json

    atomic_write_json(output_dir / "failed.json", {"error": message, "traceback": trace, "grid": grid_id()})


def _os_error_line(error: OSError) -> str:
    """A file-system failure (disk full, read-only, a file where a folder should be) in one line."""
    where = f"{error.filename}: " if error.filename else ""
    hint = " (free some space and run the same command again)" if error.errno == errno.ENOSPC else ""
    return f"{where}cannot write or read ({error.strerror or error}){hint}"


def _one_line(error: BaseException) -> str:
    """Hydra/OmegaConf messages span several lines (value, full_key, object_type): join them into one."""
    parts = [line.strip() for line in str(error).splitlines() if line.strip()]
    cause = error.__cause__
    if cause is not None and str(cause).strip() and str(cause).strip() not in " ".join(parts):
        parts += [line.strip() for line in str(cause).splitlines() if line.strip()]
    return "; ".join(parts)


def cli() -> None:
    """``persistbench <args>``: the same as ``python run.py <args>``."""
    _check_plugin_choice(sys.argv[1:], REGISTRY)
    if {"--help", "-h"} & set(sys.argv[1:]):  # ours, not Hydra's (framework/cli_help.py says why)
        from framework.cli_help import page_for

        print(page_for(sys.argv[1:], REGISTRY, CONF_DIR), end="")
        sys.exit(0)
    # Hydra would print a composition error over several lines and exit 1; with HYDRA_FULL_ERROR it
    # raises instead, and the error is reported here in one line with exit status 2, like our own.
    # HYDRA_FULL_ERROR=1 set by the user still shows the full traceback.
    # debug=true (or HYDRA_FULL_ERROR=1) shows tracebacks instead of one-line errors.
    wants_traceback = os.environ.get("HYDRA_FULL_ERROR") == "1" or "debug=true" in sys.argv[1:]
    os.environ["HYDRA_FULL_ERROR"] = "1"
    try:
        main()
    except KeyboardInterrupt:
        if wants_traceback:
            raise
        print("\ninterrupted; run the same command again to resume (finished runs are kept)", file=sys.stderr)
        sys.exit(130)
    except (ConfigCompositionException, MissingConfigException, OmegaConfBaseException, yaml.YAMLError) as error:
        if wants_traceback:
            raise
        from framework.cli_errors import unknown_key_line

        message = _one_line(error)
        fields = {f.name for table in (REGISTRY.detectors, REGISTRY.trackers) for spec in table.values()
                  for f in dataclasses.fields(spec.params)}
        line = unknown_key_line(message, sys.argv[1:], CONF_DIR, plugin_fields=fields)
        print(f"error: {line or 'config: ' + message}", file=sys.stderr)
        sys.exit(2)
    except OSError as error:  # Hydra creating or writing the run directory, before our code runs
        if wants_traceback:
            raise
        print(f"error: {_os_error_line(error)}", file=sys.stderr)
        sys.exit(2)
