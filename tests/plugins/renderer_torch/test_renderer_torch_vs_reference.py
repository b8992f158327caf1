"""The tile rasterizer against the per-pixel reference renderer (images, depth, alpha to 1e-4)."""

from __future__ import annotations

import pytest
import torch

from lsgsfw.geometry import look_at
from lsgsfw.testing import random_scene, random_views, tiny_camera
from lsgsfw_plugins.renderer_torch import TorchRenderer
from lsgsfw_plugins.renderer_torch.reference import reference_render
from renderer_torch_scenes import edge_case_camera, edge_case_scene, saturated_edge_case_scene

TOL = 1e-4


def assert_same(fast, ref, tol=TOL):
    for key in ("rgb", "depth", "alpha"):
        a, b = getattr(fast, key), getattr(ref, key)
        assert a.shape == b.shape, key
        err = (a - b).abs().max().item()
        assert err <= tol, f"{key}: max abs error {err}"


def reference_for(renderer, scene, camera, pose, background=None):
    cfg = renderer.cfg
    return reference_render(scene, camera, pose, background, cfg.near, cfg.far, cfg.eps2d, cfg.antialiased, cfg.sh_degree)


@pytest.mark.parametrize("antialiased", [False, True])
@pytest.mark.parametrize("tile_size", [4, 8, 16])
def test_edge_cases_match_reference(antialiased, tile_size):
    scene, pose = edge_case_scene(seed=1)
    camera = edge_case_camera()
    renderer = TorchRenderer({"antialiased": antialiased, "tile_size": tile_size})
    background = torch.tensor([0.1, 0.5, 0.9], dtype=torch.float64)
    fast = renderer.render(scene, camera, pose, background)
    ref = reference_for(renderer, scene, camera, pose, background)
    # the opaque stack reaches the early stop: without it alpha would be 1 - 1e-24
    assert 0.999 < fast.alpha.max() < 1 - 0.9e-4
    assert_same(fast, ref)


@pytest.mark.parametrize("antialiased", [False, True])
def test_saturated_edge_cases_match_reference(antialiased):
    """Opaque Gaussians hold alpha at the 0.99 clamp near their centres: the forward pass agrees there too."""
    scene, pose = saturated_edge_case_scene(seed=8)
    camera = edge_case_camera()
    renderer = TorchRenderer({"antialiased": antialiased})
    background = torch.tensor([0.2, 0.3, 0.4], dtype=torch.float64)
    assert_same(renderer.render(scene, camera, pose, background), reference_for(renderer, scene, camera, pose, background))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_scenes_and_cameras_match_reference(seed):
    scene, camera, poses = random_views(seed)
    renderer = TorchRenderer()
    fast = renderer.render(scene, camera, poses)
    ref = reference_for(renderer, scene, camera, poses)
    assert fast.alpha.max() > 0.5
    assert_same(fast, ref)


def test_camera_inside_the_scene_matches_reference():
    scene = random_scene(150, sh_degree=0, seed=7, dtype=torch.float64)
    pose = look_at(torch.tensor([0.1, 0.0, 0.05]), torch.tensor([1.0, 0.3, 0.0]))
    camera = tiny_camera(32, 24, fov_deg=90)
    renderer = TorchRenderer()
    assert_same(renderer.render(scene, camera, pose), reference_for(renderer, scene, camera, pose))


def test_chunking_does_not_change_the_image():
    scene, pose = edge_case_scene(seed=2)
    camera = edge_case_camera()
    whole = TorchRenderer().render(scene, camera, pose)
    chunked = TorchRenderer({"chunk_elements": 64, "cull_chunk": 7}).render(scene, camera, pose)
    assert_same(chunked, whole, tol=1e-12)


def test_sh_degree_option_truncates_bands():
    scene, pose = edge_case_scene(seed=3, sh_degree=3)
    camera = edge_case_camera()
    renderer = TorchRenderer({"sh_degree": 0})
    fast = renderer.render(scene, camera, pose)
    assert_same(fast, reference_render(scene.with_sh_degree(0), camera, pose))
    full = TorchRenderer().render(scene, camera, pose)
    assert (full.rgb - fast.rgb).abs().max() > 1e-3


def test_float32_matches_float64_reference():
    scene, pose = edge_case_scene(seed=4)
    camera = edge_case_camera()
    fast = TorchRenderer().render(scene.to(dtype=torch.float32), camera, pose.float())
    ref = reference_render(scene, camera, pose)
    # float32 may flip a fragment at the 1/255 cut-off; almost all pixels must agree closely
    for key in ("rgb", "depth", "alpha"):
        err = (getattr(fast, key).double() - getattr(ref, key)).abs()
        assert (err > 1e-3).float().mean() < 0.01, key
        assert err.median() < 1e-5, key


def test_nothing_visible_gives_background():
    scene, pose = edge_case_scene(seed=0)
    away = torch.diag(torch.tensor([-1.0, 1.0, -1.0, 1.0], dtype=torch.float64)) @ pose  # turned around
    background = torch.tensor([0.3, 0.2, 0.1], dtype=torch.float64)
    ref = reference_render(scene, edge_case_camera(), away, background)
    fast = TorchRenderer().render(scene, edge_case_camera(), away, background)
    assert_same(fast, ref)
