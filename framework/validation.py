"""Declared valid ranges of config keys, and the one-line check that enforces them (issue 13).

Why: a value that cannot work used to run anyway and be stored as a valid result (``tracker.survival=nan``
gives MOTA 1.0, ``tracker.gate_sigma=-1`` silently acts as +1, ``tracker.hypotheses=100000`` fills
the memory). Hydra only checks types, and ``nan`` is a float. So every key of every plugin's params
dataclass, and of :class:`framework.evaluation.prepare.EvalParams`, declares its range next to its
default::

    survival: float = param(0.997, gt=0, le=1)  #: per step, all objects

:func:`param` returns an ordinary :func:`dataclasses.field` (``default`` or ``default_factory``), so
Hydra's schema (:func:`framework.config._schema_of`) and ``dataclasses.asdict`` see exactly the old
defaults; the range rides in ``field.metadata[METADATA_KEY]``. The *kind* of a value (boolean,
integer, number, string, list of those, mapping, optional) comes from the field's annotation, so it
is written once. :func:`validate_values` checks a dict of values against the declarations and stops
at the first violation with one line naming the key, the value and the range::

    tracker.survival=nan: expected a finite number in (0, 1]

Cross-key rules (``low <= high`` of a pair, equal lengths of two lists) stay with the plugin that
knows them; what is declared here is what each value must satisfy alone.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Mapping, Sequence
from functools import cache
from typing import Any

import numpy as np

from framework.errors import ConfigError

#: Key of a field's metadata that holds its :class:`Range`.
METADATA_KEY = "persistbench"


@dataclasses.dataclass(frozen=True)
class Range:
    """The valid values of one config key (see :func:`param` for the meaning of each attribute)."""

    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    choices: tuple[str, ...] | None = None
    length: int | None = None
    min_length: int | None = None
    finite: bool = True
    path: bool = False
    allow_empty: bool = True
    nested_paths: tuple[str, ...] = ()
    doc: str = ""

    def __post_init__(self) -> None:
        if (self.gt is not None and self.ge is not None) or (self.lt is not None and self.le is not None):
            raise TypeError("give at most one lower bound (gt or ge) and one upper bound (lt or le)")


def param(default: Any, *, gt: float | None = None, ge: float | None = None, lt: float | None = None,
          le: float | None = None, choices: Sequence[str] | None = None, length: int | None = None,
          min_length: int | None = None, finite: bool = True, path: bool = False, allow_empty: bool = True,
          nested_paths: Sequence[str] = (), doc: str = "") -> Any:
    """A dataclass field with ``default`` and its declared range.

    Parameters
    ----------
    default
        The default value. A list or dict becomes a ``default_factory`` returning a fresh copy (as
        ``field(default_factory=lambda: [...])`` did); anything else, a tuple included, is the
        plain default.
    gt, ge, lt, le
        Bounds of a number (strictly greater, greater or equal, ...); element-wise for a list.
    choices
        The accepted strings (element-wise for a list of strings).
    length, min_length
        Exact or smallest length of a list.
    finite
        Numbers must be finite (the default: NaN and ±inf are rejected); ``False`` lets ±inf pass
        (NaN never does).
    path
        The value is a file or folder path (:func:`path_keys` lists such keys).
    allow_empty
        For strings: whether "" is accepted (it usually means "the default location").
    nested_paths
        For a mapping holding another plugin's keys: those of its keys that are paths.
    doc
        Why the range is what it is, when the bounds alone do not say.

    The kind of the value (bool, int, float, str, list, dict, optional) is read from the field's
    annotation, so ``int`` fields are integers and ``bool`` fields never pass as numbers.

    Ruff's RUF009 flags any call as the default of a list- or dict-typed field, not knowing that
    this one builds a ``default_factory``; such lines carry ``# noqa: RUF009`` (or list
    ``framework.validation.param`` in ``lint.flake8-bugbear.extend-immutable-calls``).
    """
    spec = Range(gt=gt, ge=ge, lt=lt, le=le, choices=None if choices is None else tuple(choices), length=length,
                 min_length=min_length, finite=finite, path=path, allow_empty=allow_empty,
                 nested_paths=tuple(nested_paths), doc=doc)
    metadata = {METADATA_KEY: spec}
    if isinstance(default, list):
        frozen = tuple(default)
        return dataclasses.field(default_factory=lambda: list(frozen), metadata=metadata)
    if isinstance(default, dict):
        items = tuple(default.items())
        return dataclasses.field(default_factory=lambda: dict(items), metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


@dataclasses.dataclass(frozen=True)
class Kind:
    """What a field's annotation says its values are: ``base`` is bool, int, float, str, dict or any."""

    base: str
    sequence: bool = False
    optional: bool = False


_BASES = {bool: "bool", int: "int", float: "float", str: "str"}


def _kind_of(hint: Any) -> Kind:
    """The :class:`Kind` of an annotation such as ``float``, ``list[float]``, ``str | None``."""
    optional = False
    origin = typing.get_origin(hint)
    if origin is typing.Union or origin is types.UnionType:
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        optional = len(args) < len(typing.get_args(hint))
        hint = args[0] if len(args) == 1 else Any
        origin = typing.get_origin(hint)
    if origin in (list, tuple) or hint in (list, tuple):
        args = [a for a in typing.get_args(hint) if a is not Ellipsis]
        element = _BASES.get(args[0], "any") if args else "any"
        return Kind(element, sequence=True, optional=optional)
    if origin is dict or hint is dict or origin is Mapping:
        return Kind("dict", optional=optional)
    return Kind(_BASES.get(hint, "any"), optional=optional)


@dataclasses.dataclass(frozen=True)
class Rule:
    """A field's declared :class:`Range` with the :class:`Kind` of its annotation."""

    range: Range
    kind: Kind


@cache
def rules(params_type: type) -> dict[str, Rule]:
    """The declared rule of every field of ``params_type`` that has one (fields without are unchecked)."""
    hints = typing.get_type_hints(params_type)
    out = {}
    for f in dataclasses.fields(params_type):
        spec = f.metadata.get(METADATA_KEY)
        if spec is not None:
            out[f.name] = Rule(spec, _kind_of(hints[f.name]))
    return out


def path_keys(params_type: type) -> list[str]:
    """Keys of ``params_type`` whose value is a file or folder path, in field order.

    A mapping of another plugin's keys contributes its declared ``nested_paths`` in dotted form
    (``camera_params.path``). Why: a run directory is named after the overrides that change the
    result, and a path names *where* an input lives, not a variant of the method.
    """
    out = []
    for name, rule in rules(params_type).items():
        if rule.range.path:
            out.append(name)
        out.extend(f"{name}.{key}" for key in rule.range.nested_paths)
    return out


# ----------------------------------------------------------------------------------------- messages
def _fmt(number: float) -> str:
    """A bound as short as it reads back exactly: 0, 1000, 0.5, 1e-06, 1.5707963267948966."""
    number = float(number)
    if number.is_integer() and abs(number) < 1e15:
        return str(int(number))
    short = f"{number:g}"
    return short if float(short) == number else repr(number)


def _bounds_text(spec: Range) -> str:
    low = None if spec.gt is None and spec.ge is None else ("(" if spec.gt is not None else "[",
                                                            spec.gt if spec.gt is not None else spec.ge)
    high = None if spec.lt is None and spec.le is None else (")" if spec.lt is not None else "]",
                                                             spec.lt if spec.lt is not None else spec.le)
    if low and high:
        return f" in {low[0]}{_fmt(low[1])}, {_fmt(high[1])}{high[0]}"
    if low:
        return f" {'>' if low[0] == '(' else '>='} {_fmt(low[1])}"
    if high:
        return f" {'<' if high[0] == ')' else '<='} {_fmt(high[1])}"
    return ""


_SINGULAR = {"bool": "true or false", "int": "an integer", "str": "a string", "dict": "a mapping",
             "any": "a value"}
_PLURAL = {"bool": "booleans", "int": "integers", "str": "strings", "dict": "mappings", "any": "values"}


def _scalar_text(spec: Range, base: str, plural: bool) -> str:
    if base == "float":
        text = ("finite numbers" if plural else "a finite number") if spec.finite else \
            ("numbers" if plural else "a number")
        return text + _bounds_text(spec)
    if base == "int":
        return (_PLURAL if plural else _SINGULAR)["int"] + _bounds_text(spec)
    if base == "str" and spec.choices is not None:
        return ("strings, each " if plural else "") + "one of " + ", ".join(spec.choices)
    if base == "str" and spec.path:
        text = "file or folder paths" if plural else "a file or folder path"
        return text + ("" if spec.allow_empty else " (not empty)")
    if base == "str" and not spec.allow_empty:
        return "non-empty strings" if plural else "a non-empty string"
    return (_PLURAL if plural else _SINGULAR)[base]


def describe_range(rule: Rule | Range, kind: Kind | None = None) -> str:
    """The range in words: "a finite number in (0, 1]", "an integer in [1, 1000]",
    "one of tracks, constant, lidar", "a list of 7 finite numbers > 0" (with " or null" when optional).

    ``rule`` is a :class:`Rule` or a :class:`Range` with its ``kind``.
    """
    if isinstance(rule, Rule):
        spec, kind = rule.range, rule.kind
    else:
        spec, kind = rule, kind or Kind("float")
    if kind.sequence:
        if spec.length is not None:
            head = f"a list of {spec.length}"
        elif spec.min_length == 1:
            head = "a non-empty list of"
        elif spec.min_length:
            head = f"a list of at least {spec.min_length}"
        else:
            head = "a list of"
        text = f"{head} {_scalar_text(spec, kind.base, plural=True)}"
    else:
        text = _scalar_text(spec, kind.base, plural=False)
    return text + (" or null" if kind.optional else "")


def _show(value: Any) -> str:
    """A value as it would be written on the command line (true, null, nan, [0.4, 0.4])."""
    if value is None:
        return "null"
    if isinstance(value, bool | np.bool_):
        return "true" if value else "false"
    if isinstance(value, float | np.floating):
        return repr(float(value))
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, str):
        plain = value and value.isprintable() and value.strip() == value and "," not in value
        return value if plain and not _reads_typed(value) else repr(value)
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{k}: {_show(v)}" for k, v in value.items()) + "}"
    if isinstance(value, Sequence):
        return "[" + ", ".join(_show(v) for v in value) + "]"
    return repr(value).replace("\n", " ")


def show_value(value: Any) -> str:
    """A value as the command line writes it (``true``, ``null``, ``'2019'``): how ``--help`` shows defaults."""
    return _show(value)


def _reads_typed(text: str) -> bool:
    """Whether ``text`` would read as a number, boolean or null unquoted (so "0.5" the string is shown quoted)."""
    if text.lower() in ("true", "false", "yes", "no", "on", "off", "null", "none", "~"):
        return True
    try:
        float(text)
    except ValueError:
        return False
    return True


# ----------------------------------------------------------------------------------------- checks
def _is_number(value: Any) -> bool:
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool | np.bool_)


def _in_bounds(x: float, spec: Range) -> bool:
    return ((spec.gt is None or x > spec.gt) and (spec.ge is None or x >= spec.ge)
            and (spec.lt is None or x < spec.lt) and (spec.le is None or x <= spec.le))


def _scalar_ok(value: Any, spec: Range, base: str) -> bool:
    """Whether one value (a scalar, or one element of a list) satisfies ``spec`` for ``base``."""
    if base == "bool":
        return isinstance(value, bool | np.bool_)
    if base == "int":
        return isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_) \
            and _in_bounds(int(value), spec)
    if base == "float":
        if not _is_number(value):
            return False
        x = float(value)
        if math.isnan(x) or (spec.finite and math.isinf(x)):
            return False
        return _in_bounds(x, spec)
    if base == "str":
        if not isinstance(value, str):
            return False
        if spec.choices is not None:
            return value in spec.choices
        return spec.allow_empty or bool(value.strip())
    if base == "dict":
        return isinstance(value, Mapping)
    return True


def check_value(rule: Rule, value: Any) -> str | None:
    """Why ``value`` violates ``rule`` (the text after "expected ..."), or ``None`` when it is valid."""
    spec, kind = rule.range, rule.kind
    if value is None:
        return None if kind.optional else ""
    if not kind.sequence:
        return None if _scalar_ok(value, spec, kind.base) else ""
    if isinstance(value, str | bytes | Mapping) or not isinstance(value, Sequence | np.ndarray):
        return ""
    items = list(value)
    if spec.length is not None and len(items) != spec.length:
        return f" (got {len(items)} item{'s' if len(items) != 1 else ''})"
    if spec.min_length is not None and len(items) < spec.min_length:
        return f" (got {len(items)} item{'s' if len(items) != 1 else ''})"
    for index, item in enumerate(items):
        if not _scalar_ok(item, spec, kind.base):
            return f" (item {index} is {_show(item)})"
    return None


def _violation(key: str, rule: Rule, value: Any, detail: str) -> str:
    spec, kind = rule.range, rule.kind
    if kind.base == "str" and spec.choices is not None and not kind.sequence and isinstance(value, str):
        # "unknown <key> '<value>'" is how a misspelt choice always read (e.g. "unknown preset '2020'")
        field_name = key.rsplit(".", 1)[-1]
        return f"{key}={_show(value)}: unknown {field_name} {value!r}; expected {describe_range(rule)}"
    return f"{key}={_show(value)}: expected {describe_range(rule)}{detail}"


def validate_values(params_type: type, values: Mapping[str, Any], prefix: str) -> None:
    """Check config ``values`` (key → value) against the ranges declared on ``params_type``.

    Keys that are not fields of ``params_type`` (``name``, or a misspelling that the caller reports
    itself) and fields without a declared range are skipped. ``prefix`` ("tracker", "detector",
    "eval", "detector.camera_params") starts the key in the message.

    Raises
    ------
    ConfigError
        At the first violation, in one line: ``tracker.survival=nan: expected a finite number in (0, 1]``.
    """
    declared = rules(params_type)
    for name, value in values.items():
        rule = declared.get(name)
        if rule is None:
            continue
        detail = check_value(rule, value)
        if detail is not None:
            raise ConfigError(_violation(f"{prefix}.{name}" if prefix else name, rule, value, detail))


def validate_params(params: Any, prefix: str) -> None:
    """:func:`validate_values` on a params dataclass instance (every field, defaults included)."""
    validate_values(type(params), {f.name: getattr(params, f.name) for f in dataclasses.fields(params)}, prefix)


def validate_plugin_config(spec: Any, values: Mapping[str, Any], kind: str, prefix: str | None = None) -> None:
    """Check the config ``values`` of plugin ``spec`` (a :class:`framework.api.PluginSpec`) early.

    ``kind`` is "detector" or "tracker", the key prefix of the messages unless ``prefix`` is given
    (a detector nested in another's config, e.g. "detector.camera_params"). ``run.py`` can call it
    right after composing the config, before looking for a cached result; ``PluginSpec.build``
    calls it before the factory, so no plugin is ever built from an invalid value.
    """
    validate_values(spec.params, values, kind if prefix is None else prefix)
