"""Every option of every config group composes; typos and wrong types fail with Hydra's message."""

from __future__ import annotations

from importlib.resources import files

import pytest
from hydra import compose, initialize_config_module
from hydra.core.config_store import ConfigStore
from hydra.errors import ConfigCompositionException
from omegaconf import OmegaConf

from lsgsfw.config import store_framework_configs
from lsgsfw.plugin import get_plugin_system

GROUPS = ("dataset", "renderer", "retriever", "relpose", "searcher", "refiner", "experiment")


def _options(group: str) -> list[str]:
    """Options of ``group``: YAML files in the packaged configs plus ConfigStore-only entries."""
    yaml = {p.name[:-5] for p in files("lsgsfw_conf").joinpath(group).iterdir() if p.name.endswith(".yaml")}
    stored = ConfigStore.instance().repo.get(group, {})
    store_only = {name[:-5] for name in stored if name.endswith(".yaml") and not name.endswith("_schema.yaml")}
    return sorted(yaml | store_only)


@pytest.fixture(scope="module", autouse=True)
def hydra_configs():
    store_framework_configs()
    get_plugin_system()
    with initialize_config_module("lsgsfw_conf", version_base="1.3"):
        yield


def test_default_config_composes_with_every_stage():
    cfg = compose("config")
    for group in GROUPS[:-1]:
        assert cfg[group].name, group
    assert cfg.dataset.name == "synthetic_uav"


@pytest.mark.parametrize("group", GROUPS)
def test_every_option_of_every_group_composes(group):
    options = _options(group)
    assert options, f"config group {group} has no options"
    for option in options:
        cfg = compose("config", overrides=[f"{group}={option}"] + (["dataset.root=/data"] if option == "colmap" else []))
        if group != "experiment":
            assert cfg[group].name == option, (group, option)
        OmegaConf.to_container(cfg[group] if group != "experiment" else cfg.pipeline, resolve=False)


def test_a_typo_in_a_key_fails_clearly():
    with pytest.raises(ConfigCompositionException) as info:
        compose("config", overrides=["refiner.iters=10"])
    assert "iters" in str(info.value.__cause__ or info.value)


def test_a_wrong_type_fails_clearly():
    with pytest.raises(ConfigCompositionException) as info:
        compose("config", overrides=["pipeline.phases=three"])
    assert "phases" in str(info.value.__cause__ or info.value)


def test_an_unknown_option_lists_the_available_ones():
    with pytest.raises(ConfigCompositionException) as info:
        compose("config", overrides=["refiner=does_not_exist"])
    assert "laplacian" in str(info.value)


@pytest.mark.parametrize("experiment", _options("experiment"))
def test_every_experiment_preset_builds_its_stages(experiment):
    """Settings that compose but contradict each other (e.g. a level split for another pyramid) fail at build."""
    from lsgsfw.pipeline import build_stages

    stages = build_stages(compose("config", overrides=[f"experiment={experiment}"]))
    assert stages.renderer is not None and stages.retriever is not None


def test_refine_photos_set_for_a_refiner_that_takes_none_is_refused_at_build(monkeypatch, caplog):
    import lsgsfw.pipeline as pipeline
    from lsgsfw.errors import ConfigError

    class OldRefiner:  # a test double: a refiner written before `references` existed
        def refine(self, query, camera, init_cam_from_world, scene, renderer):
            raise AssertionError("not called")

    original = pipeline._create
    monkeypatch.setattr(pipeline, "_create", lambda kind, node: OldRefiner() if kind == "refiner" else original(kind, node))
    with pytest.raises(ConfigError, match=r"pipeline.refine_photos=2: refiner=laplacian takes no database photos"):
        pipeline.build_stages(compose("config", overrides=["pipeline.refine_photos=2"]))
    assert isinstance(pipeline.build_stages(compose("config", overrides=["pipeline.refine_photos=0"])).refiner, OldRefiner)
    # the default's photos simply do not reach such a refiner
    cfg = compose("config", overrides=[])
    assert cfg.pipeline.refine_photos == 3
    with caplog.at_level("INFO", logger="lsgsfw"):
        stages = pipeline.build_stages(cfg)
        assert pipeline.make_localizer(cfg, stages, scene=None).refine_photos == 0
    assert caplog.text.count("refiner=laplacian takes no database photos") == 1  # said once per run
    with pytest.raises(ConfigError, match=r"pipeline.refine_photos=4: refiner=laplacian takes no database photos"):
        pipeline.make_localizer(compose("config", overrides=["pipeline.refine_photos=4"]), stages, scene=None)


def test_the_default_refiner_gets_the_default_photos_and_the_paper_none():
    import lsgsfw.pipeline as pipeline

    for overrides, expected in (([], 3), (["experiment=paper"], 0), (["experiment=no_mask"], 0), (["experiment=authors_code"], 0)):
        cfg = compose("config", overrides=overrides)
        assert pipeline.make_localizer(cfg, pipeline.build_stages(cfg), scene=None).refine_photos == expected, overrides
