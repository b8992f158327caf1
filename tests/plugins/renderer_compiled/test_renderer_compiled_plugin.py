"""Registration of the ``compiled`` renderer, its Hydra option, config checks, threads, the numba
cache folder and ``lsgsfw render --renderer compiled``."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from lsgsfw.commands.render import main as render_main
from lsgsfw.geometry import pose_to_qvec_tvec
from lsgsfw.io.images import read_image
from lsgsfw.io.ply import read_ply, write_ply
from lsgsfw.plugin import create_plugin_system
from lsgsfw.testing import ground_grid_scene, nadir_pose, tiny_camera
from lsgsfw_plugins.renderer_compiled import CompiledRenderer, CompiledRendererConfig, numba_setup


def test_registered_and_built_from_config():
    system = create_plugin_system(store_in_hydra=False)
    entry = system.registry.get("renderer", "compiled")
    assert entry.schema is CompiledRendererConfig
    renderer = system.registry.create("renderer", OmegaConf.structured(CompiledRendererConfig(sh_degree=0, tile_size=16)))
    assert isinstance(renderer, CompiledRenderer)
    assert renderer.cfg.sh_degree == 0 and renderer.cfg.tile_size == 16


def test_hydra_option_composes():
    from hydra import compose, initialize_config_module

    from lsgsfw.cli import _prepare_hydra

    _prepare_hydra()
    with initialize_config_module(config_module="lsgsfw_conf", version_base="1.3"):
        cfg = compose(config_name="config", overrides=["renderer=compiled", "renderer.antialiased=true"])
    assert cfg.renderer.name == "compiled" and cfg.renderer.antialiased is True
    assert CompiledRenderer(cfg.renderer).cfg.antialiased is True


def test_defaults_and_bad_values():
    assert CompiledRenderer().cfg == CompiledRendererConfig()
    with pytest.raises(ValueError, match="near"):
        CompiledRenderer({"near": 0.0})
    with pytest.raises(ValueError, match="tile_size"):
        CompiledRenderer({"tile_size": 0})
    with pytest.raises(ValueError, match="tile_size"):  # the kernels' per-tile state holds at most 32 x 32 pixels
        CompiledRenderer({"tile_size": 33})
    assert CompiledRenderer({"tile_size": 32}).cfg.tile_size == 32
    with pytest.raises(ValueError, match="num_threads"):
        CompiledRenderer({"num_threads": -1})
    with pytest.raises(ValueError, match="cam_from_world must be"):
        CompiledRenderer().render(ground_grid_scene(size=4), tiny_camera(8, 6), torch.eye(3))


def test_kernel_threads_follow_torch(monkeypatch):
    import numba

    renderer = CompiledRenderer()
    monkeypatch.setattr(torch, "get_num_threads", lambda: 1)
    renderer.set_threads()
    assert numba.get_num_threads() == 1
    CompiledRenderer({"num_threads": 64}).set_threads()  # more than numba started with: all of them
    assert numba.get_num_threads() == numba.config.NUMBA_NUM_THREADS
    renderer.set_threads()


def test_threads_do_not_change_the_image_or_the_gradient():
    import numba

    scene = ground_grid_scene(size=24, spacing=0.2)
    camera = tiny_camera(40, 30)
    results = []
    for threads in sorted({1, numba.config.NUMBA_NUM_THREADS}):
        pose = nadir_pose(3.0, x=0.1).double().requires_grad_(True)
        out = CompiledRenderer({"num_threads": threads}).render(scene, camera, pose)
        out.rgb.sum().backward()
        results.append((out.rgb.detach(), pose.grad))
    for rgb, grad in results[1:]:
        assert torch.equal(rgb, results[0][0])
        torch.testing.assert_close(grad, results[0][1], rtol=1e-12, atol=1e-12)


def test_cache_folder_falls_back_when_the_package_is_read_only(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", "")  # unset for the code; monkeypatch restores what it sets
    monkeypatch.setenv("LSGSFW_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(numba_setup, "_writable", lambda folder: str(folder).startswith(str(tmp_path)))
    import numba.core.config

    monkeypatch.setattr(numba.core.config, "CACHE_DIR", numba.core.config.CACHE_DIR)
    assert numba_setup.configure_numba_cache() == tmp_path / "cache" / "numba"
    assert numba.core.config.CACHE_DIR == str(tmp_path / "cache" / "numba")
    monkeypatch.setenv("NUMBA_CACHE_DIR", "")
    monkeypatch.setattr(numba_setup, "_writable", lambda folder: False)
    with pytest.raises(RuntimeError, match="set NUMBA_CACHE_DIR"):
        numba_setup.configure_numba_cache()


def test_cache_folder_is_the_package_when_writable(monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", "")
    monkeypatch.setattr(numba_setup, "_writable", lambda folder: True)
    assert numba_setup.configure_numba_cache() is None


def test_render_command_with_the_compiled_renderer(tmp_path):
    map_path = tmp_path / "map.ply"
    write_ply(map_path, ground_grid_scene(size=16, spacing=0.3))
    camera = tiny_camera(40, 30)
    pose = nadir_pose(3.0, x=0.2)
    qvec, tvec = pose_to_qvec_tvec(pose)
    out = tmp_path / "view.png"
    argv = [str(map_path), "--out", str(out), "--pose", *map(str, qvec + tvec), "--renderer", "compiled",
            "--intrinsics", str(camera.fx), str(camera.fy), str(camera.cx), str(camera.cy), "--size", "40", "30"]
    assert render_main(argv) == 0
    with torch.no_grad():
        ref = CompiledRenderer().render(read_ply(map_path), camera, pose)
    assert (read_image(out) - ref.rgb).abs().max() <= 0.5 / 255 + 1e-6
    assert np.allclose(np.load(tmp_path / "view.depth.npy"), ref.depth.numpy(), atol=1e-5)
    assert ref.alpha.mean() > 0.5


def test_pixels_leave_the_tiles_without_a_wanted_pixel_empty():
    """render(pixels=) composites only the 8x8 tiles holding a wanted pixel: the rest is the background."""
    renderer, camera, pose = CompiledRenderer(), tiny_camera(40, 30), nadir_pose(3.0)
    scene = ground_grid_scene(size=32, spacing=0.25)
    wanted = torch.zeros(30, 40, dtype=torch.bool)
    wanted[9, 10] = True  # in the tile of rows 8-15, columns 8-15
    background = torch.tensor([0.1, 0.2, 0.3])
    full = renderer.render(scene, camera, pose, background)
    part = renderer.render(scene, camera, pose, background, pixels=wanted)
    in_tile = torch.zeros_like(wanted)
    in_tile[8:16, 8:16] = True
    assert (full.alpha > 0.5).all()
    assert torch.equal(part.rgb[in_tile], full.rgb[in_tile]) and torch.equal(part.depth[in_tile], full.depth[in_tile])
    assert (part.alpha[~in_tile] == 0).all() and (part.depth[~in_tile] == 0).all()
    assert torch.equal(part.rgb[~in_tile], background.expand(int((~in_tile).sum()), 3))
