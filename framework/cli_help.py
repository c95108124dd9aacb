"""``python run.py --help``: what a user can run, from the registry and ``conf/``, in well under a second.

Why not Hydra's help: its stock text lists internal config groups and says nothing of the modes, and it
lists the groups by building one config repository per group (each a deep copy of every registered
schema): about 1.2 s of a 2.3 s ``--help``. This page is made from the same sources the runner uses —
the registered modes, detectors and trackers with their one-line summaries, and the experiment presets
with the first comment line of their YAML — so it cannot fall out of date. Hydra's own options stay one
flag away (``--hydra-help``), and ``--cfg job`` prints every key of a run with its value.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from framework.plugins import Registry

#: The settings most runs change, with what they take (the full list: ``python run.py --cfg job``).
COMMON_SETTINGS = (
    ("dataset.scenes=paper", "paper | train | all | [0, 3] | [\"1:181-447\"] (sequence 1, frames 181..446)"),
    ("dataset.lidar=auto", "auto | real | simulated (a stand-in) | none"),
    ("dataset.root=<folder>", "a KITTI tracking tree (default: the embedded copy in data/kitti)"),
    ("results_dir=results", "where runs, tables, figures and caches are written (relative to the working "
                            "directory)"),
    ("progress=false", "no progress output (else one bar a run on a terminal, a line a scene in a log)"),
    ("force=true", "rerun even when a finished run has the same cache key"),
    ("seed=0", "the seed of every random draw (simulated lidar, subselection)"),
)


def _rows(items: list[tuple[str, str]], indent: str = "  ") -> list[str]:
    width = max((len(name) for name, _ in items), default=0)
    return [f"{indent}{name.ljust(width)}  {text}".rstrip() for name, text in items]


def _first_sentence(path: Path) -> str:
    """The first sentence of a YAML file's leading comment (after ``# @package``), up to ":" or "."."""
    words = []
    for line in path.read_text().splitlines():
        text = line.strip()
        if text.startswith("# @package"):
            continue
        if not text.startswith("#") or text.startswith("#   "):  # the comment ended, or a command line starts
            break
        words.append(text.lstrip("#").strip())
    joined = " ".join(words)
    ends = [i for i in (joined.find(": "), joined.find(". ")) if i >= 0]
    return (joined[:min(ends)] if ends else joined.rstrip(".:"))


def help_text(registry: Registry, conf_dir: Path) -> str:
    """The page ``--help`` prints."""
    lines = ["PersistBench: vehicle multi-object trackers and 3-D detectors on the KITTI tracking benchmark.", "",
             "usage: python run.py [mode=<mode>] [detector=<name>] [tracker=<name>] [key=value ...]",
             "       python run.py -m key=a,b ...      a grid (Hydra multirun); add hydra/launcher=joblib "
             "hydra.launcher.n_jobs=2",
             "       persistbench ...                  the same command, from any directory (pip install -e .)", ""]
    lines += ["modes (mode=..., default run):"]
    lines += _rows([(name, spec.summary) for name, spec in sorted(registry.modes.items())])
    lines += ["", "detectors (detector=..., default pointrcnn):"]
    lines += _rows([(name, spec.summary) for name, spec in sorted(registry.detectors.items())])
    lines += ["", "trackers (tracker=..., default pdfmht):"]
    lines += _rows([(name, spec.summary) for name, spec in sorted(registry.trackers.items())])
    presets = sorted((conf_dir / "experiment").glob("*.yaml"))
    lines += ["", "experiment presets (+experiment=..., note the +):"]
    lines += _rows([(path.stem, _first_sentence(path)) for path in presets])
    lines += ["", "common settings:"]
    lines += _rows(list(COMMON_SETTINGS))
    lines += ["", "more:",
              *_rows([("python run.py tracker=pdfmht --cfg job", "every key of that run, with its value"),
                      ("python run.py tracker=pdfmht --help", "every key of that tracker (or detector=<name>): "
                       "default, range, meaning"),
                      ("python run.py --hydra-help", "Hydra's own options"),
                      ("README.md", "what each result means")])]
    return "\n".join(lines) + "\n"


def _value(text: str) -> Any:
    """A command-line value as Hydra would read it (``true``, ``0.5``, ``[1, 2]``), or the text itself."""
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def page_for(argv: list[str], registry: Registry, conf_dir: Path) -> str:
    """What ``run.py <argv> --help`` prints: the plugin pages of the ``detector=``/``tracker=`` choices given
    (:mod:`framework.param_help`), else the overview (:func:`help_text`).

    ``tracker.<key>=<value>`` arguments are shown as that key's value (and resolve presets).
    """
    from framework.param_help import plugin_page

    pages = []
    for kind, table in (("detector", registry.detectors), ("tracker", registry.trackers)):
        overrides = {}
        for arg in (a.lstrip("+") for a in argv if "=" in a):
            key, value = arg.split("=", 1)
            if key.startswith(f"{kind}.") and "." not in key[len(kind) + 1:]:
                overrides[key[len(kind) + 1:]] = _value(value)
        for arg in argv:
            if arg.startswith(f"{kind}="):
                for name in arg.split("=", 1)[1].split(","):
                    if name in table:
                        pages.append(plugin_page(table[name], kind, conf_dir, overrides))
    return "\n".join(pages) if pages else help_text(registry, conf_dir)
