"""``python run.py tracker=pdfmht --help``: every key of a plugin with its default, range and explanation.

Why from the params dataclass and not from Hydra: the dataclass is the one place a key is declared — its
default (``param(...)``), its range (the :class:`framework.validation.Range` the run checks values
against, worded by :func:`framework.validation.describe_range`, so the page and the error message can
never disagree) and its explanation, the ``#:`` comment written beside or above the field (or, for a
params class documented the numpy way, its ``Attributes`` section). Hydra's own help shows the
composed YAML, where AB3DMOT's "take the preset's value" keys read ``null``; here such a key shows what
the preset resolves it to, when the params object can say (a ``resolve()`` method returning an object
with the same attribute names).
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import io
import re
import textwrap
import tokenize
from functools import cache
from pathlib import Path
from typing import Any

import yaml

from framework.validation import describe_range, rules, show_value


@dataclasses.dataclass(frozen=True)
class KeyHelp:
    """One config key of a plugin as the help page shows it."""

    key: str
    default: str
    range: str
    doc: str


def _comments(source: str) -> dict[int, tuple[str, bool]]:
    """Line number → (``#:`` comment text, whether the comment is alone on its line)."""
    out: dict[int, tuple[str, bool]] = {}
    for token in tokenize.generate_tokens(io.StringIO(source).readline):
        if token.type == tokenize.COMMENT and token.string.startswith("#:"):
            alone = not token.line[:token.start[1]].strip()
            out[token.start[0]] = (token.string[2:].strip(), alone)
    return out


def _attribute_docs(doc: str) -> dict[str, str]:
    """The numpy-style ``Attributes`` section of a class docstring: name → its description in one line."""
    lines = inspect.cleandoc(doc or "").splitlines()
    out: dict[str, str] = {}
    try:
        start = next(i for i, line in enumerate(lines[:-1]) if line.strip() == "Attributes"
                     and set(lines[i + 1].strip()) == {"-"}) + 2
    except StopIteration:
        return out
    name = None
    for line in lines[start:]:
        if not line.strip():
            name = None if name is None or out.get(name) else name
            continue
        if not line.startswith(" "):
            if not re.fullmatch(r"\w+", line.strip()):
                break  # the section ended (a paragraph after it)
            name = line.strip()
            out[name] = ""
        elif name is not None:
            out[name] = f"{out[name]} {line.strip()}".strip()
    return {key: text.replace("``", "") for key, text in out.items() if text}


@cache
def field_docs(params_type: type) -> dict[str, str]:
    """The explanation of each field of ``params_type`` (and of its dataclass bases), from its source.

    A field's ``#:`` comments: the lines right above it, the one at the end of its line(s), and
    lines below it that start with ``#: ^`` (a continuation, as in PDFMHT's ``process_noise``).
    """
    out: dict[str, str] = {}
    for klass in reversed(params_type.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        out.update(_attribute_docs(klass.__doc__ or ""))
        try:
            source = textwrap.dedent(inspect.getsource(klass))
        except (OSError, TypeError):
            continue
        comments = _comments(source)
        body = ast.parse(source).body[0]
        for node in getattr(body, "body", []):
            if not (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)):
                continue
            above, line = [], node.lineno - 1
            while line in comments and comments[line][1] and not comments[line][0].startswith("^"):
                above.insert(0, comments[line][0])
                line -= 1
            beside = [comments[n][0] for n in range(node.lineno, (node.end_lineno or node.lineno) + 1)
                      if n in comments and not comments[n][1]]
            below, line = [], (node.end_lineno or node.lineno) + 1
            while line in comments and comments[line][1] and comments[line][0].startswith("^"):
                below.append(comments[line][0].lstrip("^ "))
                line += 1
            text = "; ".join(part for part in (" ".join(above), *beside, *below) if part)
            if text:
                out[node.target.id] = text.replace("``", "")
    return out


def _yaml_values(conf_dir: Path, kind: str, name: str) -> dict[str, Any]:
    """The values a plugin's ``conf/<kind>/<name>.yaml`` sets over the dataclass defaults (e.g. a path)."""
    path = conf_dir / kind / f"{name}.yaml"
    if not path.is_file():
        return {}
    data = yaml.safe_load(path.read_text()) or {}
    return {k: v for k, v in data.items() if k not in ("defaults", "name")} if isinstance(data, dict) else {}


def _resolved(params_type: type, values: dict[str, Any]) -> Any:
    """What a params object with ``None`` = "decided elsewhere" keys resolves to (``resolve()``), or None."""
    try:
        params = params_type(**values)
        resolve = getattr(params, "resolve", None)
        return resolve() if callable(resolve) else None
    except Exception:  # a help page must not fail on a value the run itself would reject in one line
        return None


def _as_declared(value: Any, rule: Any) -> Any:
    """A command-line value read as YAML (``2022`` an int) converted as Hydra would for a string key."""
    if rule is not None and rule.kind.base == "str" and not rule.kind.sequence and value is not None:
        return str(value)
    return value


def plugin_keys(spec: Any, kind: str, conf_dir: Path, overrides: dict[str, Any] | None = None) -> list[KeyHelp]:
    """Every key ``<kind>.<field>`` of plugin ``spec`` (a :class:`framework.api.PluginSpec`), in field order.

    ``overrides`` (field → value from the command line) are shown as the value and passed to the
    params' ``resolve()``, so ``tracker=ab3dmot tracker.preset=2022 --help`` shows the 2022 values.
    """
    declared, docs = rules(spec.params), field_docs(spec.params)
    overrides = {key: _as_declared(value, declared.get(key)) for key, value in (overrides or {}).items()}
    from_yaml = _yaml_values(conf_dir, kind, spec.name)
    known = {f.name for f in dataclasses.fields(spec.params)}
    resolved = _resolved(spec.params, {k: v for k, v in overrides.items() if k in known})
    out = []
    for f in dataclasses.fields(spec.params):
        if f.name in overrides:
            value: Any = overrides[f.name]
        elif f.name in from_yaml:
            value = from_yaml[f.name]
        else:
            value = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        shown = show_value(value)
        if value is None and resolved is not None and hasattr(resolved, f.name):
            shown = f"null (= {show_value(getattr(resolved, f.name))} from the preset)"
        rule = declared.get(f.name)
        out.append(KeyHelp(f"{kind}.{f.name}", shown, describe_range(rule) if rule else "",
                           " ".join(part for part in (docs.get(f.name, ""),
                                                      f"({rule.range.doc})" if rule and rule.range.doc else "")
                                    if part)))
    return out


def plugin_page(spec: Any, kind: str, conf_dir: Path, overrides: dict[str, Any] | None = None) -> str:
    """The ``--help`` section of one plugin: its summary, then one entry per key."""
    lines = [f"{kind} {spec.name}: {spec.summary}".rstrip(": "),
             f"  keys ({kind}.<key>=<value>; defaults from {spec.params.__module__}.{spec.params.__qualname__}):"]
    for item in plugin_keys(spec, kind, conf_dir, overrides):
        lines.append(f"  {item.key}={item.default}" + (f"    [{item.range}]" if item.range else ""))
        if item.doc:
            lines += textwrap.wrap(item.doc, width=110, initial_indent="      ", subsequent_indent="      ")
    return "\n".join(lines) + "\n"
