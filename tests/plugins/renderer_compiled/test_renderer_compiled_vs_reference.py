"""Images, depth and alpha of the compiled renderer against the per-pixel reference oracle and renderer=torch."""

from __future__ import annotations

import pytest
import torch

from compiled_test_support import (
    aerial_view, assert_same_render, edge_case_camera, edge_case_scene, psnr, reference_for, saturated_edge_case_scene,
)
from lsgsfw.geometry import look_at
from lsgsfw.testing import random_scene, random_views, tiny_camera
from lsgsfw_plugins.renderer_compiled import CompiledRenderer
from lsgsfw_plugins.renderer_torch import TorchRenderer
from lsgsfw_plugins.renderer_torch.reference import reference_render


@pytest.mark.parametrize("antialiased", [False, True])
@pytest.mark.parametrize("tile_size", [4, 8, 16, 32])
def test_edge_cases_match_reference(antialiased, tile_size):
    """Gaussians behind the camera, at the near plane, off screen, huge, thin, invisible, and an opaque stack."""
    scene, pose = edge_case_scene(seed=1)
    camera = edge_case_camera()
    renderer = CompiledRenderer({"antialiased": antialiased, "tile_size": tile_size})
    background = torch.tensor([0.1, 0.5, 0.9], dtype=torch.float64)
    fast = renderer.render(scene, camera, pose, background)
    # the opaque stack reaches the early stop: without it alpha would be 1 - 1e-24
    assert 0.999 < fast.alpha.max() < 1 - 0.9e-4
    assert_same_render(fast, reference_for(renderer, scene, camera, pose, background), tol=1e-10)


@pytest.mark.parametrize("antialiased", [False, True])
def test_saturated_edge_cases_match_reference(antialiased):
    """Opaque Gaussians hold alpha at the 0.99 clamp near their centres."""
    scene, pose = saturated_edge_case_scene(seed=8)
    camera = edge_case_camera()
    renderer = CompiledRenderer({"antialiased": antialiased})
    background = torch.tensor([0.2, 0.3, 0.4], dtype=torch.float64)
    fast = renderer.render(scene, camera, pose, background)
    assert_same_render(fast, reference_for(renderer, scene, camera, pose, background), tol=1e-10)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_scenes_and_batched_cameras_match_reference(seed):
    scene, camera, poses = random_views(seed)
    renderer = CompiledRenderer()
    fast = renderer.render(scene, camera, poses)
    assert fast.rgb.shape == (3, camera.height, camera.width, 3)
    assert fast.alpha.max() > 0.5
    assert_same_render(fast, reference_for(renderer, scene, camera, poses), tol=1e-10)


def test_camera_inside_the_scene_matches_reference():
    scene = random_scene(150, sh_degree=0, seed=7, dtype=torch.float64)
    pose = look_at(torch.tensor([0.1, 0.0, 0.05]), torch.tensor([1.0, 0.3, 0.0]))
    camera = tiny_camera(32, 24, fov_deg=90)
    renderer = CompiledRenderer()
    assert_same_render(renderer.render(scene, camera, pose), reference_for(renderer, scene, camera, pose), tol=1e-10)


def test_sh_degree_option_truncates_bands():
    scene, pose = edge_case_scene(seed=3, sh_degree=3)
    camera = edge_case_camera()
    fast = CompiledRenderer({"sh_degree": 0}).render(scene, camera, pose)
    assert_same_render(fast, reference_render(scene.with_sh_degree(0), camera, pose), tol=1e-10)
    full = CompiledRenderer().render(scene, camera, pose)
    assert (full.rgb - fast.rgb).abs().max() > 1e-3


def test_float32_matches_float64_reference():
    scene, pose = edge_case_scene(seed=4)
    camera = edge_case_camera()
    fast = CompiledRenderer().render(scene.to(dtype=torch.float32), camera, pose.float())
    assert fast.rgb.dtype == torch.float32
    ref = reference_render(scene, camera, pose)
    # float32 may flip a fragment at the 1/255 cut-off; almost all pixels must agree closely
    for key in ("rgb", "depth", "alpha"):
        err = (getattr(fast, key).double() - getattr(ref, key)).abs()
        assert (err > 1e-3).float().mean() < 0.01, key
        assert err.median() < 1e-5, key
    assert psnr(fast.rgb, ref.rgb) >= 50.0


def test_turned_around_matches_reference():
    scene, pose = edge_case_scene(seed=0)
    away = torch.diag(torch.tensor([-1.0, 1.0, -1.0, 1.0], dtype=torch.float64)) @ pose  # turned around
    background = torch.tensor([0.3, 0.2, 0.1], dtype=torch.float64)
    fast = CompiledRenderer().render(scene, edge_case_camera(), away, background)
    assert_same_render(fast, reference_render(scene, edge_case_camera(), away, background), tol=1e-10)


@pytest.mark.parametrize("antialiased", [False, True])
def test_matches_torch_renderer_in_float32(antialiased):
    scene, camera, pose = aerial_view(80, 60)
    cfg = {"antialiased": antialiased}
    fast = CompiledRenderer(cfg).render(scene, camera, pose)
    torch_out = TorchRenderer(cfg).render(scene, camera, pose)
    assert fast.num_visible == torch_out.num_visible > 1000
    assert psnr(fast.rgb, torch_out.rgb) >= 50.0
    assert (fast.alpha - torch_out.alpha).abs().median() < 1e-5
