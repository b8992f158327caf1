"""Gradients of the tile rasterizer: central finite differences in float64, and the reference's autograd."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from lsgsfw.geometry import apply_increment
from lsgsfw_plugins.renderer_torch import TorchRenderer
from lsgsfw_plugins.renderer_torch.reference import reference_render
from renderer_torch_scenes import (
    assert_gaussian_gradient_matches_finite_differences, edge_case_camera, edge_case_scene, make_weights,
    saturated_edge_case_scene, weighted_loss,
)

STEP = 1e-7  # small: 3DGS is discontinuous where a fragment crosses the 1/255 cut-off


@pytest.fixture(params=[False, True], ids=["classic", "antialiased"])
def renderer(request):
    return TorchRenderer({"antialiased": request.param})


def test_pose_gradient_matches_finite_differences(renderer):
    scene, pose = edge_case_scene(seed=5, sh_degree=2, near_plane=False)
    camera = edge_case_camera()
    weights = make_weights(camera)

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


def test_batched_pose_gradients_match_finite_differences():
    scene, pose = edge_case_scene(seed=9, sh_degree=1, near_plane=False)
    camera = edge_case_camera()
    renderer = TorchRenderer()
    poses = torch.stack([pose, apply_increment(torch.tensor([0.1, -0.05, 0.2, 0.02, -0.03, 0.01], dtype=torch.float64), pose)])
    weights = make_weights(camera, batch=(2,))

    def loss(xi):
        return weighted_loss(renderer.render(scene, camera, apply_increment(xi, poses)), weights)

    xi = torch.zeros(2, 6, dtype=torch.float64, requires_grad=True)
    loss(xi).backward()
    g = torch.Generator().manual_seed(3)
    direction = torch.randn(2, 6, generator=g, dtype=torch.float64)
    with torch.no_grad():
        numeric = (loss(STEP * direction) - loss(-STEP * direction)) / (2 * STEP)
    analytic = (xi.grad * direction).sum()
    assert torch.allclose(analytic, numeric, rtol=1e-5), (analytic, numeric)


@pytest.mark.parametrize("param", ["means", "quats", "scales", "opacities", "sh"])
def test_gaussian_parameter_gradients_match_finite_differences(renderer, param):
    assert_gaussian_gradient_matches_finite_differences(renderer, param, directions=3)


@pytest.mark.parametrize("saturated", [False, True], ids=["plain", "saturated"])
def test_gradients_match_reference_autograd(saturated):
    scene, pose = (saturated_edge_case_scene if saturated else edge_case_scene)(seed=8, sh_degree=2)
    camera = edge_case_camera()
    weights = make_weights(camera, seed=2)
    background = torch.tensor([0.2, 0.3, 0.4], dtype=torch.float64)
    grads = []
    for render in (TorchRenderer().render, reference_render):
        leaves = {f.name: getattr(scene, f.name).clone().requires_grad_(True) for f in dataclasses.fields(scene)}
        xi = torch.zeros(6, dtype=torch.float64, requires_grad=True)
        bg = background.clone().requires_grad_(True)
        out = render(type(scene)(**leaves), camera, apply_increment(xi, pose), bg)
        weighted_loss(out, weights).backward()
        grads.append({"pose": xi.grad, "background": bg.grad, **{k: v.grad for k, v in leaves.items()}})
    fast, ref = grads
    for key in ref:
        assert torch.allclose(fast[key], ref[key], rtol=1e-6, atol=1e-8), key
