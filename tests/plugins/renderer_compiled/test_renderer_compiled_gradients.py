"""Gradients of the compiled renderer: the reference's autograd, central finite differences, renderer=torch."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from compiled_test_support import (
    aerial_view, all_gradients, assert_close_gradients, assert_gaussian_gradient_matches_finite_differences, edge_case_camera, edge_case_scene, make_weights, saturated_edge_case_scene,
    weighted_loss,
)
from lsgsfw.geometry import apply_increment
from lsgsfw_plugins.renderer_compiled import CompiledRenderer
from lsgsfw_plugins.renderer_torch import TorchRenderer
from lsgsfw_plugins.renderer_torch.reference import reference_render

STEP = 1e-7  # small: 3DGS is discontinuous where a fragment crosses the 1/255 cut-off


@pytest.mark.parametrize("antialiased", [False, True], ids=["classic", "antialiased"])
@pytest.mark.parametrize("saturated", [False, True], ids=["plain", "saturated"])
def test_gradients_match_reference_autograd(saturated, antialiased):
    """Pose, background and every Gaussian field; 'saturated': fragments at the 0.99 clamp have no gradient."""
    scene, pose = (saturated_edge_case_scene if saturated else edge_case_scene)(seed=8, sh_degree=3)
    camera = edge_case_camera()
    weights = make_weights(camera, seed=2)
    background = torch.tensor([0.2, 0.3, 0.4], dtype=torch.float64)
    fast = all_gradients(CompiledRenderer({"antialiased": antialiased}).render, scene, camera, pose, background, weights)

    def reference(*args):
        return reference_render(*args, antialiased=antialiased)

    ref = all_gradients(reference, scene, camera, pose, background, weights)
    assert_close_gradients(fast, ref, rtol=1e-9)  # float64: far tighter than the 1e-4


def test_gradients_of_a_loss_over_some_tiles_match_reference_autograd():
    """The refiner's mask leaves whole tiles without gradient, and the backward skips them: every field's
    gradient still agrees, a tile with a single weighted pixel included."""
    scene, pose = edge_case_scene(seed=5, sh_degree=2)
    camera = edge_case_camera()
    w_rgb, w_depth, w_alpha = make_weights(camera, seed=6)
    kept = torch.zeros(camera.height, camera.width, dtype=torch.bool)
    kept[:8, :16] = True  # two whole 8 x 8 tiles
    kept[20, 30] = True  # one pixel of another tile
    weights = (w_rgb * kept[..., None], w_depth * kept, w_alpha * kept)
    background = torch.tensor([0.3, 0.2, 0.1], dtype=torch.float64)
    fast = all_gradients(CompiledRenderer({"tile_size": 8}).render, scene, camera, pose, background, weights)
    ref = all_gradients(reference_render, scene, camera, pose, background, weights)
    assert any(float(g.abs().sum()) > 0 for g in fast.values())
    assert_close_gradients(fast, ref, rtol=1e-9)


def test_batched_gradients_match_reference_autograd():
    scene, pose = edge_case_scene(seed=9, sh_degree=1)
    camera = edge_case_camera()
    poses = torch.stack([pose, apply_increment(torch.tensor([0.1, -0.05, 0.2, 0.02, -0.03, 0.01], dtype=torch.float64), pose)])
    weights = make_weights(camera, batch=(2,), seed=4)
    background = torch.tensor([0.5, 0.1, 0.2], dtype=torch.float64)
    fast = all_gradients(CompiledRenderer().render, scene, camera, poses, background, weights)
    ref = all_gradients(reference_render, scene, camera, poses, background, weights)
    assert_close_gradients(fast, ref, rtol=1e-9)


@pytest.mark.parametrize("antialiased", [False, True], ids=["classic", "antialiased"])
def test_pose_gradient_matches_finite_differences(antialiased):
    scene, pose = edge_case_scene(seed=5, sh_degree=2, near_plane=False)
    camera = edge_case_camera()
    weights = make_weights(camera)
    renderer = CompiledRenderer({"antialiased": antialiased})

    def loss(xi):
        return weighted_loss(renderer.render(scene, camera, apply_increment(xi, pose)), weights)

    xi = torch.zeros(6, dtype=torch.float64, requires_grad=True)
    loss(xi).backward()
    numeric = torch.zeros(6, dtype=torch.float64)
    for i in range(6):
        step = torch.zeros(6, dtype=torch.float64)
        step[i] = STEP
        with torch.no_grad():
            numeric[i] = (loss(step) - loss(-step)) / (2 * STEP)
    assert torch.allclose(xi.grad, numeric, rtol=1e-4, atol=1e-4 * numeric.abs().max()), (xi.grad, numeric)


@pytest.mark.parametrize("param", ["means", "quats", "scales", "opacities", "sh"])
def test_gaussian_gradients_match_finite_differences(param):
    assert_gaussian_gradient_matches_finite_differences(CompiledRenderer(), param, directions=2)


def test_float32_gradients_match_torch_renderer():
    """The refiner's and the trainer's case: float32, pose and Gaussian gradients, to 1e-4 relative."""
    scene, camera, pose = aerial_view(64, 48)
    weights = tuple(w.float() for w in make_weights(camera, seed=3))
    background = torch.tensor([0.1, 0.2, 0.3])
    fast = all_gradients(CompiledRenderer().render, scene, camera, pose, background, weights)
    ref = all_gradients(TorchRenderer().render, scene, camera, pose, background, weights)
    assert_close_gradients(fast, ref, rtol=1e-4)


def test_pose_only_gradient_skips_nothing_it_needs():
    """With only the pose requiring a gradient (the refiner), it equals the one of a full backward."""
    scene, pose = edge_case_scene(seed=6, sh_degree=2)
    camera = edge_case_camera()
    weights = make_weights(camera, seed=5)
    renderer = CompiledRenderer()
    xi = torch.zeros(6, dtype=torch.float64, requires_grad=True)
    weighted_loss(renderer.render(scene, camera, apply_increment(xi, pose)), weights).backward()
    full = all_gradients(renderer.render, scene, camera, pose, torch.zeros(3, dtype=torch.float64), weights)
    torch.testing.assert_close(xi.grad, full["pose"], rtol=1e-12, atol=1e-12)
