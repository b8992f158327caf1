"""renderer=gsplat as a plugin: registry, Hydra config group, backend choice and its refusals."""

from __future__ import annotations

import sys

import pytest
import torch
from hydra import compose, initialize_config_module

from lsgsfw.config import store_framework_configs
from lsgsfw.plugin import get_plugin_system
from gsplat_test_support import requires_gsplat


def test_registered_by_its_plugin_without_importing_gsplat():
    entry = get_plugin_system().registry.get("renderer", "gsplat")
    assert entry.plugin == "renderer_gsplat"


def test_hydra_selects_it_by_name():
    store_framework_configs()
    get_plugin_system()
    with initialize_config_module("lsgsfw_conf", version_base="1.3"):
        cfg = compose("config", overrides=["renderer=gsplat", "renderer.antialiased=true", "renderer.backend=torch_reference"])
    assert cfg.renderer.name == "gsplat" and cfg.renderer.antialiased and cfg.renderer.backend == "torch_reference"


@requires_gsplat
def test_the_registry_builds_a_renderer_that_renders():
    from lsgsfw.testing import ground_grid_scene, nadir_pose, tiny_camera

    renderer = get_plugin_system().registry.create("renderer", {"name": "gsplat"})
    out = renderer.render(ground_grid_scene(8), tiny_camera(16, 12), nadir_pose(2.0))
    assert out.rgb.shape == (12, 16, 3) and out.alpha.max() > 0.5 and out.num_visible > 0


@requires_gsplat
def test_a_cpu_scene_renders_through_the_check_path_under_auto():
    from lsgsfw_plugins.renderer_gsplat import GsplatRenderer

    assert GsplatRenderer().backend_for(torch.device("cpu")) == "torch_reference"
    assert GsplatRenderer({"backend": "torch_reference"}).backend_for(torch.device("cuda")) == "torch_reference"


@requires_gsplat
@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the refusal on a machine without CUDA")
def test_backend_cuda_without_cuda_is_refused_in_one_line():
    from lsgsfw_plugins.renderer_gsplat import GsplatRenderer

    with pytest.raises(ValueError, match="backend=cuda: CUDA is not available") as info:
        GsplatRenderer({"backend": "cuda"})
    assert "\n" not in str(info.value)


@requires_gsplat
def test_invalid_settings_are_refused():
    from lsgsfw_plugins.renderer_gsplat import GsplatRenderer

    for bad, match in (({"backend": "opengl"}, "backend=opengl"), ({"near": 0.0}, "near"), ({"tile_size": 0}, "tile_size")):
        with pytest.raises(ValueError, match=match):
            GsplatRenderer(bad)


def test_missing_gsplat_says_how_to_install(monkeypatch):
    from lsgsfw_plugins.renderer_gsplat.renderer import GsplatRenderer

    monkeypatch.setitem(sys.modules, "gsplat", None)  # import gsplat now raises ImportError
    with pytest.raises(ImportError, match=r"pip install -e '\.\[gsplat\]'"):
        GsplatRenderer()
