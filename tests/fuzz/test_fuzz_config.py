"""Fuzzing the configuration: random bad ``key=value`` overrides of the Hydra config, then the plugins built
from it and the scene list resolved from it.

Contract: composing either fails with Hydra's or OmegaConf's own error (``ConfigCompositionException``,
``ValidationError``, ...), or the composed values either build (detector, tracker, evaluation settings,
scenes) or raise our ``PersistBenchError`` in one line. A bare ``ValueError``/``TypeError`` is a bug.

A full ``hydra.compose`` costs ~0.2 s, so most cases apply the overrides to a composed config the way
Hydra does (its override parser, then ``ConfigLoaderImpl._apply_overrides_to_config``); a smaller
property checks that this gives exactly what ``hydra.compose`` gives.
"""

from __future__ import annotations

import copy
import dataclasses
from functools import cache
from pathlib import Path

import pytest
from fuzz_support import CASES, ERRORS, KITTI, call, fuzz_test
from hydra import compose, initialize_config_dir
from hydra._internal.config_loader_impl import ConfigLoaderImpl
from hydra.core.global_hydra import GlobalHydra
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import HydraException
from hypothesis import strategies as st
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from framework.config import CONF_DIR, register_configs, settings_from_config
from framework.errors import PersistBenchError
from framework.evaluation.prepare import EvalParams
from framework.kitti.layout import resolve_scenes
from framework.plugins import build_registry

REGISTRY = build_registry()
register_configs(REGISTRY)
DETECTORS = sorted(REGISTRY.detectors)
TRACKERS = sorted(REGISTRY.trackers)
PARSER = OverridesParser.create()

#: What composing may raise: Hydra's and OmegaConf's own errors (the command line's job is to print them
#: in one line, see test_fuzz_cli.py).
CONFIG_ERRORS = (HydraException, OmegaConfBaseException)


@cache
def base_config(detector: str, tracker: str) -> DictConfig:
    """The composed config of one detector/tracker pair (cached: composing is slow)."""
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides=[f"detector={detector}", f"tracker={tracker}"])


def _fields(params: type) -> list[str]:
    return [f.name for f in dataclasses.fields(params)]


VALUES = (
    "abc", "", "null", "None", "nan", "inf", "-inf", "1e400", "-1e400", "1e308", "-1", "0", "1", "2", "0.5", "-0.5",
    "3.7", "1_0", "true", "false", "yes", "[]", "[1]", "[1,2]", "[0.1,0.2,0.3]", "[a,b]", "[nan,1]", "[[1,2]]",
    "{}", "{a:1}", "'1.0'", '"x y"', "${oops}", "${detector.name}", "${tracker}", "${oc.env:PB_NOPE}", "???",
    "paper", "all", "train", "[0]", "[0,3]", "[99]", "[-1]", "'0:0-5'", "['1:181-447']", "['0:5-3']", "[[0,0,5]]",
    "[[0,0,5],[0,3,9]]", "['0:0-999999']", "[true]", "[1.5]", "real", "simulated", "none", "auto", "é", "💥",
    "a=b", "1 2", "\\", "'", "%", "(1)", "int(1)", "choice(1,2)", "range(3)",
)


def value() -> st.SearchStrategy[str]:
    return st.one_of(
        st.sampled_from(VALUES),
        st.floats(allow_nan=False, allow_infinity=False).map(repr),
        st.integers(-(2**70), 2**70).map(str),
        st.lists(st.sampled_from(("1", "-2", "0.5", "x", "nan", "[]")), max_size=6).map(lambda v: f"[{','.join(v)}]"),
    )


@st.composite
def overrides(draw: st.DrawFn, detectors: tuple[str, ...] = tuple(DETECTORS),
              trackers: tuple[str, ...] = tuple(TRACKERS)) -> tuple[str, str, list[str]]:
    """(detector, tracker, ["key=value", ...]) with keys of the chosen plugins, eval and dataset, plus typos.

    Config *groups* (``detector=``, ``eval=``) are chosen by name, not by value: the pair is drawn here, and
    a misspelt plugin name is ``run.py``'s own check (``tests/cli``).
    """
    detector, tracker = draw(st.sampled_from(detectors)), draw(st.sampled_from(trackers))
    keys = ([f"detector.{k}" for k in _fields(REGISTRY.detectors[detector].params)]
            + [f"tracker.{k}" for k in _fields(REGISTRY.trackers[tracker].params)]
            + [f"eval.{k}" for k in _fields(EvalParams)]
            + ["dataset.scenes", "dataset.lidar", "detector.name", "tracker.nme", "detector.max_xx", "seed",
               "progress", "force"])
    out = []
    for _ in range(draw(st.integers(1, 4))):
        key = draw(st.sampled_from(keys))
        prefix = draw(st.sampled_from(("",) * 8 + ("+", "++", "~")))
        out.append(f"{prefix}{key}" if prefix == "~" and draw(st.booleans()) else f"{prefix}{key}={draw(value())}")
    return detector, tracker, out


#: The default run's pair and the cheapest tracker: the fast subset composes only these (0.2 s each).
FAST_PAIRS = {"detectors": ("pointrcnn",), "trackers": ("pdfmht", "none")}


def apply(detector: str, tracker: str, lines: list[str]) -> DictConfig:
    """``lines`` applied to the composed config as ``hydra.compose`` applies them."""
    cfg = copy.deepcopy(base_config(detector, tracker))
    ConfigLoaderImpl._apply_overrides_to_config(PARSER.parse_overrides(lines), cfg)
    return cfg


def use(cfg: DictConfig, tmp: Path) -> None:
    """What a run does with the config before its first frame: settings, plugins, scenes."""
    settings = settings_from_config(cfg, tmp, "")
    REGISTRY.get("detector", settings.detector["name"]).build(settings.detector)
    REGISTRY.get("tracker", settings.tracker["name"]).build(settings.tracker)
    resolve_scenes(settings.scenes, KITTI)


def _check_composed(case: tuple[str, str, list[str]]) -> None:
    detector, tracker, lines = case
    _, error = call("config (overrides → plugins, scenes)",
                    lambda: use(apply(detector, tracker, lines), Path("unused-output-dir")),
                    expected=(PersistBenchError, *CONFIG_ERRORS))
    if isinstance(error, PersistBenchError):
        assert len(str(error).splitlines()) == 1, str(error)


test_config_overrides_fuzz_fast = fuzz_test(_check_composed, [overrides(**FAST_PAIRS)], 40)
test_config_overrides_fuzz = fuzz_test(_check_composed, [overrides()], 1000, slow=True)


def _outcome(function) -> tuple[str, object]:
    try:
        cfg = function()
    except CONFIG_ERRORS as error:
        return "error", type(error).__name__
    return "ok", OmegaConf.to_container(cfg, resolve=False)


def _same_as_compose(case: tuple[str, str, list[str]]) -> None:
    """The fast path above gives what ``hydra.compose`` gives (same error kind, or the same config)."""
    detector, tracker, lines = case
    fast = _outcome(lambda: apply(detector, tracker, lines))
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        full = _outcome(lambda: compose("config", overrides=[f"detector={detector}", f"tracker={tracker}", *lines]))
    CASES["config (hydra.compose)"] += 1
    ERRORS["config (hydra.compose)"] += full[0] == "error"
    assert fast[0] == full[0], (fast, full)
    if fast[0] == "ok":
        assert fast[1] == full[1]


test_config_fast_path_matches_compose_fast = fuzz_test(_same_as_compose, [overrides(**FAST_PAIRS)], 4)
test_config_fast_path_matches_compose = fuzz_test(_same_as_compose, [overrides()], 60, slow=True)


def test_seed_that_is_not_an_integer_is_a_config_error() -> None:
    """``seed=abc`` used to compose and then escape ``settings_from_config`` as a bare ValueError."""
    for value in ("abc", "1.5", "true"):
        with pytest.raises(PersistBenchError, match=r"seed=.*expected an integer"):
            use(apply("pointrcnn", "none", [f"seed={value}"]), Path("unused-output-dir"))


@pytest.mark.parametrize("value", ["[1,2]", "5", "null"])
def test_dataset_root_that_is_not_a_path_is_a_config_error(value: str) -> None:
    with pytest.raises(PersistBenchError):
        use(apply("pointrcnn", "none", [f"dataset.root={value}"]), Path("unused-output-dir"))


def test_negative_seed_is_a_config_error() -> None:
    with pytest.raises(PersistBenchError):
        use(apply("pointrcnn", "none", ["seed=-1"]), Path("unused-output-dir"))
