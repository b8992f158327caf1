"""``lsgsfw render`` and the synthetic generator build their renderer through the registry."""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
import pytest
import torch

import lsgsfw.plugin.manager as manager
from lsgsfw.commands.render import main
from lsgsfw.geometry import pose_to_qvec_tvec
from lsgsfw.io.images import read_image
from lsgsfw.io.ply import write_ply
from lsgsfw.plugin import BLOCK_ENV_VAR, UnknownComponentError, create_plugin_system, hookimpl
from lsgsfw.testing import MockRenderer, ground_grid_scene, nadir_pose, tiny_camera


@dataclass
class PlaneRendererConfig:
    name: str = "plane"
    extent: float = 1e9


class PlaneRendererPlugin:
    """A third-party-style plugin whose renderer is the analytic plane of :class:`MockRenderer`."""

    __name__ = "plane_renderer_plugin"

    @hookimpl
    def lsgsfw_register(self, registry):
        registry.add("renderer", "plane", lambda cfg: MockRenderer(extent=cfg.extent), PlaneRendererConfig)


@pytest.fixture
def plugin_system(monkeypatch):
    """The process-wide plugin system replaced by one that also has the ``plane`` renderer."""
    system = create_plugin_system(extra_plugins=(PlaneRendererPlugin(),), store_in_hydra=False)
    monkeypatch.setattr(manager, "get_plugin_system", lambda: system)
    return system


def render_argv(tmp_path, *extra: str) -> list[str]:
    map_path = tmp_path / "map.ply"
    write_ply(map_path, ground_grid_scene(size=8, spacing=0.3))
    camera = tiny_camera(20, 16)
    qvec, tvec = pose_to_qvec_tvec(nadir_pose(3.0))
    return [str(map_path), "--out", str(tmp_path / "view.png"), "--pose", *map(str, qvec + tvec),
            "--intrinsics", str(camera.fx), str(camera.fy), str(camera.cx), str(camera.cy), "--size", "20", "16", *extra]


def test_render_uses_the_renderer_named_on_the_command_line(tmp_path, plugin_system):
    assert main(render_argv(tmp_path, "--renderer", "plane", "--renderer-option", "extent=0.5")) == 0
    camera = tiny_camera(20, 16)
    with torch.no_grad():
        expected = MockRenderer(extent=0.5).render(None, camera, nadir_pose(3.0))
    assert (read_image(tmp_path / "view.png") - expected.rgb).abs().max() <= 0.5 / 255 + 1e-6
    assert np.allclose(np.load(tmp_path / "view.alpha.npy"), expected.alpha.numpy())
    assert 0 < expected.alpha.mean() < 1  # the option reached the renderer: the plane is cut off


def test_render_rejects_unknown_renderers_and_options(tmp_path, plugin_system):
    with pytest.raises(SystemExit, match="no renderer named 'nope'.*plane"):
        main(render_argv(tmp_path, "--renderer", "nope"))
    with pytest.raises(SystemExit, match="bad option for renderer 'plane'.*sh_degree"):
        main(render_argv(tmp_path, "--renderer", "plane", "--sh-degree", "1"))


@pytest.mark.parametrize("change, message", [
    (("--size", "20", "-3"), "--size 20 -3 must be positive"),
    (("--intrinsics", "0", "10", "10", "8"), "focal lengths > 0"),
    (("--intrinsics", "nan", "10", "10", "8"), "needs finite values"),
    (("--scale", "0"), "--scale 0.0 must be finite and > 0"),
    (("--out", "view.txt"), "needs an image extension"),
])
def test_render_refuses_bad_arguments_in_one_line(tmp_path, plugin_system, change, message):
    argv = render_argv(tmp_path, "--renderer", "plane")
    if change[0] in argv:  # the flag's values replaced by the bad ones
        flag = argv.index(change[0])
        argv[flag:flag + len(change)] = change
    else:
        argv += change
    with pytest.raises(SystemExit, match=re.escape(message)):
        main(argv)
    assert not (tmp_path / "view.png").exists()


def test_generator_default_renderer_respects_disabled_plugins(monkeypatch):
    from lsgsfw.data.synthetic_uav.generate import _default_renderer

    monkeypatch.setenv(BLOCK_ENV_VAR, "renderer_torch")
    system = create_plugin_system(store_in_hydra=False)
    monkeypatch.setattr(manager, "get_plugin_system", lambda: system)
    with pytest.raises(UnknownComponentError, match="renderer_torch: blocked"):
        _default_renderer()
