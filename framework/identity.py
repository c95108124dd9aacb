"""What a run's numbers depend on besides its config: the code, and whether its inputs are the embedded ones.

Three questions, one module:

* **Which code?** :func:`code_identity` — PersistBench's version, one sha256 over every ``.py``
  file of ``framework/`` and ``plugins/``, and for every plugin module that lives outside this
  repository (a third-party distribution) its distribution name, version and a digest of its
  module files. Computed once per process (≈150 small files, a few milliseconds).
* **Embedded inputs, untouched?** ``data/SHA256SUMS`` lists the digest of every embedded file;
  :func:`embedded_status` compares a run's input ledger with it, so a run on an edited copy of
  the embedded data — or on a user path — is never shown beside the paper's numbers.
* **Which directory?** :func:`input_token` — a short digest of every path-valued setting that
  points outside the embedded data, so that runs on different inputs never share a directory.
"""

from __future__ import annotations

import functools
import hashlib
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

import framework

REPO_ROOT = Path(framework.__file__).resolve().parents[1]
EMBEDDED_DATA = REPO_ROOT / "data"
EMBEDDED_MANIFEST = EMBEDDED_DATA / "SHA256SUMS"
SOURCE_PACKAGES = ("framework", "plugins")


def _digest_files(paths: list[Path], relative_to: Path) -> str:
    h = hashlib.sha256()
    for path in sorted(paths):
        h.update(str(path.relative_to(relative_to)).encode() + b"\0")
        h.update(path.read_bytes())
    return h.hexdigest()


def _module_files(module: Any) -> list[Path]:
    """The ``.py`` files of a module (all of its package when it is a package)."""
    paths = [Path(p) for p in getattr(module, "__path__", [])]
    if paths:
        return [f for p in paths for f in p.rglob("*.py")]
    file = getattr(module, "__file__", None)
    return [Path(file)] if file else []


def _version() -> str:
    try:
        return metadata.version("persistbench")
    except metadata.PackageNotFoundError:
        return "unknown (not installed)"


@functools.cache
def source_digest() -> str:
    """sha256 over every ``.py`` file of this checkout's ``framework/`` and ``plugins/``."""
    files = [f for package in SOURCE_PACKAGES for f in (REPO_ROOT / package).rglob("*.py")]
    return _digest_files(files, REPO_ROOT)


def _distribution_of(module_name: str) -> tuple[str, str]:
    top = module_name.split(".")[0]
    names = metadata.packages_distributions().get(top, [])
    if not names:
        return "unknown", "unknown"
    return names[0], metadata.version(names[0])


def code_identity(plugin_modules: list[Any] | None = None) -> dict[str, Any]:
    """PersistBench's version and source digest, and every external plugin's distribution and digest.

    ``plugin_modules`` are the registered plugin modules (:func:`framework.plugins.make_plugin_manager`
    ``.get_plugins()``); the ones inside this repository are covered by :func:`source_digest`.
    """
    plugins = {}
    for module in plugin_modules or []:
        files = _module_files(module)
        if not files or all(f.resolve().is_relative_to(REPO_ROOT) for f in files):
            continue
        name = getattr(module, "__name__", repr(module))
        dist, version = _distribution_of(name)
        root = Path(getattr(module, "__file__", files[0])).resolve().parent
        plugins[name] = {"distribution": dist, "version": version,
                         "sha256": _digest_files([f.resolve() for f in files], root)}
    return {"persistbench_version": _version(), "source_sha256": source_digest(), "python": sys.version.split()[0],
            "plugins": dict(sorted(plugins.items()))}


@functools.cache
def current_code_identity() -> dict[str, Any]:
    """:func:`code_identity` of this process's code and registered plugins, as a run stores it (JSON-plain).

    Reports compare it with each run's ``metrics.json["identity"]["code"]``: a run made by other code is
    shown with a mark, because its numbers are what *that* code gave, not necessarily what this one gives.
    """
    import json

    from framework.plugins import make_plugin_manager  # lazy: identity is imported by the plugin layer's users

    return json.loads(json.dumps(code_identity(make_plugin_manager().get_plugins()), default=str))


@functools.cache
def embedded_digests() -> dict[str, str]:
    """Absolute path → sha256 of every embedded data file, from ``data/SHA256SUMS``."""
    if not EMBEDDED_MANIFEST.is_file():
        return {}
    out = {}
    for line in EMBEDDED_MANIFEST.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            digest, _, name = line.partition("  ")
            out[str((EMBEDDED_DATA / name).resolve())] = digest
    return out


def write_embedded_manifest() -> int:
    """Rewrite ``data/SHA256SUMS`` from the files under ``data/`` (run after changing embedded data)."""
    from framework.inputs import file_digest
    from framework.io import atomic_write_text

    files = sorted(p for p in EMBEDDED_DATA.rglob("*") if p.is_file() and p != EMBEDDED_MANIFEST)
    lines = [f"{file_digest(p)}  {p.relative_to(EMBEDDED_DATA).as_posix()}" for p in files]
    header = "# sha256 of every embedded data file: python -m framework.identity --write-manifest rewrites it\n"
    atomic_write_text(EMBEDDED_MANIFEST, header + "\n".join(lines) + "\n")
    embedded_digests.cache_clear()
    return len(lines)


def embedded_status(files: dict[str, str]) -> tuple[bool, list[str]]:
    """Whether every input file of a ledger is an unmodified embedded file, and the ones that are not.

    The second item lists user files (outside ``data/``) and edited embedded files ("…: modified").
    """
    known = embedded_digests()
    foreign = []
    for path, digest in sorted(files.items()):
        if path not in known:
            foreign.append(path)
        elif known[path] != digest:
            foreign.append(f"{path}: modified (not the embedded file)")
    return not foreign, foreign


def is_embedded_path(value: str) -> bool:
    """True for an empty value, a path inside the embedded ``data/`` folder, or a bare name that is not a
    file or folder here (a plugin's name for an embedded file, e.g. ``detector.model=bt630``)."""
    if not value:
        return True
    path = Path(value).expanduser()
    if "/" not in value and not path.exists():
        return True
    return path.resolve().is_relative_to(EMBEDDED_DATA)


def input_token(paths: dict[str, str]) -> str:
    """8 hex digits naming the non-embedded paths of ``key → path`` ("" when every path is embedded)."""
    outside = {key: str(Path(v).expanduser().resolve()) for key, v in paths.items() if not is_embedded_path(str(v))}
    if not outside:
        return ""
    text = "\n".join(f"{key}={value}" for key, value in sorted(outside.items()))
    return hashlib.sha256(text.encode()).hexdigest()[:8]


if __name__ == "__main__":
    if sys.argv[1:] == ["--write-manifest"]:
        print(f"{write_embedded_manifest()} files -> {EMBEDDED_MANIFEST}")
    else:
        print(code_identity())
