"""Registration of the ``torch`` renderer, its Hydra option and config handling."""

from __future__ import annotations

import pytest
from omegaconf import OmegaConf

from lsgsfw.plugin import create_plugin_system
from lsgsfw_plugins.renderer_torch import TorchRenderer, TorchRendererConfig


def test_registered_and_built_from_config():
    system = create_plugin_system(store_in_hydra=False)
    entry = system.registry.get("renderer", "torch")
    assert entry.schema is TorchRendererConfig
    renderer = system.registry.create("renderer", OmegaConf.structured(TorchRendererConfig(sh_degree=0, tile_size=4)))
    assert isinstance(renderer, TorchRenderer)
    assert renderer.cfg.sh_degree == 0 and renderer.cfg.tile_size == 4


def test_hydra_option_composes():
    from hydra import compose, initialize_config_module

    from lsgsfw.cli import _prepare_hydra

    _prepare_hydra()
    with initialize_config_module(config_module="lsgsfw_conf", version_base="1.3"):
        cfg = compose(config_name="config", overrides=["renderer=torch", "renderer.sh_degree=0", "renderer.antialiased=true"])
    assert cfg.renderer.name == "torch" and cfg.renderer.sh_degree == 0 and cfg.renderer.antialiased is True
    assert TorchRenderer(cfg.renderer).cfg.antialiased is True


def test_defaults_and_bad_values():
    assert TorchRenderer().cfg == TorchRendererConfig()
    with pytest.raises(ValueError, match="near"):
        TorchRenderer({"near": 0.0})
    with pytest.raises(ValueError, match="tile_size"):
        TorchRenderer({"tile_size": -1})
    for bad in ({"cull_index_chunk": 0}, {"cull_index_min_gaussians": -1}, {"chunk_elements": 0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            TorchRenderer(bad)
