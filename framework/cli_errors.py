"""One line for a misspelt config key: ``unknown key tracker.genuty; did you mean tracker.genuity?``.

Why not Hydra's message: for a key that is not in the config it says "To append to your config use
+tracker.genuty=false", which is the wrong fix — every config group here is a struct (a plugin's params
dataclass), so the appended key would be rejected by the plugin or silently unused. The right fix is
almost always the spelling, which :mod:`difflib` finds among the keys of the config composed with the
same choices (``detector=``, ``tracker=``, ``+experiment=``, ...). Only a key under a free mapping
(``detector.camera_params``, another plugin's keys) is legitimately added with a ``+``, so only there
does the message mention it. Hydra raises before our code runs, so this is called from the handler in
:func:`framework.cli.cli`, on the error path only (``--help`` and runs pay nothing for it).
"""

from __future__ import annotations

import difflib
import re
from pathlib import Path
from typing import Any

_OVERRIDE = re.compile(r"Could not override '([^']+)'")
_APPEND = re.compile(r"Could not append to config\. An item is already at '([^']+)'")
#: Overrides that choose what is composed (kept when composing the candidates); the rest set values.
_CHOICES = ("detector=", "tracker=", "dataset=", "eval=", "+experiment=", "+row=", "experiment=", "row=")


def _leaves(node: Any, prefix: str = "") -> list[str]:
    from omegaconf import DictConfig

    out = []
    for key in node:
        full = f"{prefix}{key}"
        value = node._get_node(key) if isinstance(node, DictConfig) else None
        if isinstance(value, DictConfig) and key != "hydra":
            out.append(full)
            out += _leaves(value, f"{full}.")
        else:
            out.append(full)
    return out


def _known_keys(argv: list[str], conf_dir: Path) -> list[str]:
    """Every key of the config composed with the group choices of ``argv`` (first of a sweep's values)."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()  # the failed run's Hydra may still be initialised
    choices = [arg.split(",")[0] for arg in argv if arg.startswith(_CHOICES)]
    try:
        with initialize_config_dir(str(conf_dir), version_base="1.3"):
            cfg = compose("config", overrides=choices)
    except Exception:  # the choices themselves are broken: Hydra's message covers that
        return []
    return _leaves(cfg)


def _value_of(argv: list[str], key: str) -> str | None:
    for arg in argv:
        name, _, value = arg.lstrip("+~").partition("=")
        if name == key:
            return value
    return None


def unknown_key_line(message: str, argv: list[str], conf_dir: Path, mappings: set[str] | None = None,
                     plugin_fields: set[str] | None = None) -> str | None:
    """Our line for Hydra's "Could not override 'k'" / "An item is already at 'k'", or None for other errors.

    ``mappings``: keys whose value is a free mapping (a ``dict`` field, e.g. ``detector.camera_params``),
    where a new key is added with ``+``; by default the mappings of the composed config with no declared
    keys are found from the message's ``Dict[`` reference type. ``plugin_fields``: the key names of every
    registered plugin, the candidates inside such a mapping.
    """
    appended = _APPEND.search(message)
    if appended:
        key = appended.group(1)
        return f"{key} exists already: set it without the +, {key}={_value_of(argv, key) or '<value>'}"
    found = _OVERRIDE.search(message)
    if not found:
        return None
    key = found.group(1)
    parent = key.rpartition(".")[0]
    known = _known_keys(argv, conf_dir)
    free_mapping = bool(parent) and (parent in (mappings or set())
                                     or "reference_type=Dict[" in message.replace(" ", ""))
    # a key's likely spelling is a sibling's (a mapping of another plugin's keys: any plugin's key names)
    names = {k.rpartition(".")[2] for k in known if k.rpartition(".")[0] == parent}
    if free_mapping:
        names |= set(plugin_fields or ())
    close = [f"{parent}.{name}" if parent else name
             for name in difflib.get_close_matches(key.rpartition(".")[2], sorted(names), n=1, cutoff=0.6)]
    close = close or difflib.get_close_matches(key, known, n=1, cutoff=0.8)
    line = f"unknown key {key}" + (f"; did you mean {close[0]}?" if close else "")
    if free_mapping:
        value = _value_of(argv, key) or "<value>"
        line = f"unknown key {key}; " + (f"did you mean +{close[0]}={value}? " if close else "") + \
            f"({parent} holds another plugin's keys: a new one is added with a +)"
    elif not close:
        choices = " ".join(a for a in argv if a.startswith(_CHOICES))
        line += f"; `python run.py {choices + ' ' if choices else ''}--cfg job` lists the keys"
    return line
