"""The run's variant and directory come from the composed config, compared with the plugins' defaults.

A row (``+row=<name>``) is a plain config: its run directory and ``variant`` must be those of the equivalent
command line, and every paper row's variant is pinned here, because reports and older runs under
``results/runs`` find runs by these names.
"""

from __future__ import annotations

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.hydra_config import HydraConfig
from omegaconf import OmegaConf

from framework.config import CONF_DIR, format_value, register_configs, run_variant
from framework.experiments import CONF_ROW
from framework.plugins import build_registry
from framework.rows import read_row, row_variant

REGISTRY = build_registry()

#: The variant of every row: part of its run directory's name (results/runs/<detector>/<tracker>-<variant>).
ROW_VARIANTS = {
    "monogrnet-camera_only": "",
    "monogrnet-cutoff_camera_only": "detector.min_probability=0.65",
    "monogrnet-cutoff_fusion": "+detector.camera_params.min_probability=0.65",
    "monogrnet-cutoff_fusion_wo_detectability": "+detector.camera_params.min_probability=0.65,detectability=false",
    "monogrnet-cutoff_fusion_wo_genuity":
        "+detector.camera_params.min_probability=0.65,genuity=false,no_genuity_min_probability=0",
    "monogrnet-fusion": "",
    "monogrnet-fusion_wo_detectability": "detectability=false",
    "monogrnet-fusion_wo_genuity": "genuity=false",
    "pointrcnn-ab3dmot": "",
    "pointrcnn-cutoff_ab3dmot": "detector.min_probability=0.5",
    "pointrcnn-cutoff_pdfmht": "detector.min_probability=0.5",
    "pointrcnn-cutoff_wo_detectability": "detectability=false,detector.min_probability=0.5",
    "pointrcnn-cutoff_wo_genuity": "detector.min_probability=0.5,genuity=false,no_genuity_min_probability=0",
    "pointrcnn-pdfmht": "",
    "pointrcnn-wo_detectability": "detectability=false",
    "pointrcnn-wo_genuity": "genuity=false",
    "realsim-pointrcnn_lidar_visibility": "visibility=lidar",
    "voxeljones-ab3dmot": "",
    "voxeljones-cutoff_ab3dmot": "detector.min_probability=0.35",
    "voxeljones-cutoff_pdfmht": "detector.min_probability=0.35",
    "voxeljones-cutoff_subselect": "detector.min_probability=0.35,detector.subselect=0.33",
    "voxeljones-cutoff_wo_detectability": "detectability=false,detector.min_probability=0.35",
    "voxeljones-cutoff_wo_genuity": "detector.min_probability=0.35,genuity=false,no_genuity_min_probability=0",
    "voxeljones-pdfmht": "",
    "voxeljones-subselect": "detector.subselect=0.33",
    "voxeljones-wo_detectability": "detectability=false",
    "voxeljones-wo_genuity": "genuity=false",
}


@pytest.fixture(scope="module")
def named():
    """``overrides → (run directory, sweep subdirectory, variant)`` as ``run.py`` would name the run."""
    register_configs(REGISTRY)
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        def name(overrides: list[str]) -> tuple[str, str, str]:
            cfg = compose("config", overrides=overrides, return_hydra_config=True)
            HydraConfig.instance().set_config(cfg)
            job = compose("config", overrides=overrides)
            return (str(OmegaConf.select(cfg, "hydra.run.dir")), str(OmegaConf.select(cfg, "hydra.sweep.subdir")),
                    run_variant(job, REGISTRY))
        yield name


def test_every_row_is_pinned() -> None:
    assert sorted(ROW_VARIANTS) == sorted(p.stem for p in CONF_ROW.glob("*.yaml"))


@pytest.mark.parametrize("row", sorted(ROW_VARIANTS))
def test_a_row_and_its_command_line_name_the_same_run(named, row: str) -> None:
    config = read_row(CONF_ROW / f"{row}.yaml")
    via_row = named([f"+row={row}"])
    via_cli = named([f"detector={config.detector}", f"tracker={config.tracker}", *config.overrides])
    assert via_row == via_cli
    assert via_row[2] == ROW_VARIANTS[row] == row_variant(config, REGISTRY)
    suffix = f"-{ROW_VARIANTS[row]}" if ROW_VARIANTS[row] else ""
    assert via_row[0] == f"results/runs/{config.detector}/{config.tracker}{suffix}"


@pytest.mark.parametrize(("overrides", "variant"), [
    ([], ""),
    (["tracker.genuity=true"], ""),  # the default: no variant
    (["detector.min_probability=0.03"], ""),  # PointRCNN's default cut
    (["dataset.scenes=paper", "dataset.lidar=auto", "seed=0"], ""),
    (["tracker.genuity=False"], "genuity=false"),
    (["detector.min_probability=0.5"], "detector.min_probability=0.5"),
    (["dataset.scenes=train"], "dataset.scenes=train"),
    (['dataset.scenes=["0"]', "dataset.lidar=real", "tracker.visibility=lidar"],
     "dataset.lidar=real,dataset.scenes=['0'],visibility=lidar"),
    (["tracker.hypotheses=10"], "hypotheses=10"),
    (["tracker=ab3dmot", "tracker.preset=2022"], "preset=2022"),
    (["tracker.no_genuity_min_probability=0"], "no_genuity_min_probability=0"),  # not "0.0"
    (["seed=3", "eval.iou_threshold=0.5"], "eval.iou_threshold=0.5,seed=3"),
    (["detector.min_probability=0.5", "force=true", "progress=false", "debug=true"], "detector.min_probability=0.5"),
    (["+experiment=real_vs_sim", "+row=voxeljones-pdfmht", "dataset.lidar=real"], "dataset.lidar=real"),
])
def test_the_variant_is_every_value_off_its_default(named, overrides: list[str], variant: str) -> None:
    assert named(overrides)[2] == variant


def test_values_show_as_the_command_line_writes_them() -> None:
    assert [format_value(v) for v in (False, 0.0, 0.5, 10, [0, 2], "train")] == \
        ["false", "0", "0.5", "10", "[0, 2]", "train"]


def test_tune_passes_on_only_the_data_and_cache_settings_off_their_defaults(named) -> None:
    from framework.tune import passed_on_of

    named([])  # inside the fixture's Hydra context
    assert passed_on_of(compose("config", overrides=["mode=tune", "+tune.block=pointrcnn", "results_dir=/tmp/r"])) == []
    cfg = compose("config", overrides=["seed=2", "dataset.root=/tmp/k", "dataset.lidar=real", "force=true",
                                       "tracker.genuity=false", "dataset.lidar_cache=/tmp/c"])
    assert passed_on_of(cfg) == ["dataset.root=/tmp/k", "dataset.lidar=real", "dataset.lidar_cache=/tmp/c", "seed=2",
                                 "force=true"]
