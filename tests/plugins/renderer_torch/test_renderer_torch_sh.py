"""Spherical-harmonics colour: degree-0 value, view dependence, the sh_degree option."""

from __future__ import annotations

import math

import pytest
import torch

from lsgsfw.geometry import apply_increment, look_at
from lsgsfw.testing import random_scene, tiny_camera
from lsgsfw_plugins.renderer_torch import TorchRenderer
from lsgsfw_plugins.renderer_torch.sh import C0, ShColorRows, sh_basis, sh_to_color


def colours(renderer, scene, camera, pose):
    """Per-Gaussian colours ``[N, 3]`` (in Gaussian order) of the visible Gaussians."""
    proj = renderer.project(scene, camera, pose[None])
    out = torch.full((len(scene), 3), float("nan"), dtype=scene.dtype)
    out[proj.gaussian_index] = proj.colors
    return out


def test_degree_zero_colour_is_dc_times_c0_plus_half():
    scene = random_scene(50, sh_degree=0, seed=1, dtype=torch.float64)
    got = colours(TorchRenderer(), scene, tiny_camera(64, 48, fov_deg=100), look_at(torch.tensor([0.0, -3.0, 0.0]), torch.zeros(3)))
    seen = ~got.isnan().any(-1)
    assert seen.sum() > 30
    assert torch.allclose(got[seen], (scene.sh[seen, 0] * C0 + 0.5).clamp_min(0))


def test_orbiting_changes_colour_only_with_higher_bands():
    camera = tiny_camera(64, 48, fov_deg=100)
    pose_a = look_at(torch.tensor([0.0, -3.0, 0.5]), torch.zeros(3))
    pose_b = look_at(torch.tensor([2.0, -2.0, 1.5]), torch.zeros(3))
    for degree in range(4):
        scene = random_scene(40, sh_degree=degree, seed=2, dtype=torch.float64)
        a = colours(TorchRenderer(), scene, camera, pose_a)
        b = colours(TorchRenderer(), scene, camera, pose_b)
        both = ~(a.isnan().any(-1) | b.isnan().any(-1))
        diff = (a[both] - b[both]).abs().max()
        assert (diff < 1e-12) if degree == 0 else (diff > 1e-3), (degree, diff)


def test_turning_the_camera_in_place_keeps_colours():
    """The view direction runs from the camera centre to the mean, not along the optical axis."""
    scene = random_scene(40, sh_degree=3, seed=3, dtype=torch.float64)
    camera = tiny_camera(64, 48, fov_deg=120)
    pose = look_at(torch.tensor([0.0, -3.0, 0.5]), torch.zeros(3))
    turned = apply_increment(torch.tensor([0.0, 0.0, 0.0, 0.0, 0.15, 0.05], dtype=torch.float64), pose)  # about the centre
    a = colours(TorchRenderer(), scene, camera, pose)
    b = colours(TorchRenderer(), scene, camera, turned)
    both = ~(a.isnan().any(-1) | b.isnan().any(-1))
    assert both.sum() > 20
    assert torch.allclose(a[both], b[both], atol=1e-12)


def test_basis_is_orthonormal_on_the_sphere():
    """Monte-Carlo check of the real SH basis up to degree 3: E[Y_i Y_j] = delta_ij / (4 pi)."""
    g = torch.Generator().manual_seed(0)
    dirs = torch.randn(400_000, 3, generator=g, dtype=torch.float64)
    dirs = dirs / dirs.norm(dim=-1, keepdim=True)
    basis = sh_basis(dirs, 3)  # [S, 16]
    gram = basis.T @ basis / dirs.shape[0] * 4 * math.pi
    assert torch.allclose(gram, torch.eye(16, dtype=torch.float64), atol=2e-2)


def test_colour_clamps_negative_values_at_zero():
    sh = torch.full((1, 1, 3), -10.0)
    assert (sh_to_color(sh, torch.tensor([[0.0, 0.0, 1.0]])) == 0).all()


@pytest.mark.parametrize("degree", [0, 1, 2, 3])
def test_colour_rows_match_autograd_oracle(degree):
    """ShColorRows (hand-written backward) against sh_to_color (plain autograd), float64."""
    g = torch.Generator().manual_seed(degree)
    num = 200
    sh = (torch.randn(num, (degree + 1) ** 2, 3, generator=g, dtype=torch.float64) * 0.6).requires_grad_()
    dirs = (torch.randn(3, num, generator=g, dtype=torch.float64) * 3.0).requires_grad_()
    weights = torch.randn(num, 3, generator=g, dtype=torch.float64)
    got = ShColorRows.apply(sh, dirs).t()
    sh_ref, dirs_ref = sh.detach().clone().requires_grad_(), dirs.detach().clone().requires_grad_()
    want = sh_to_color(sh_ref, dirs_ref.t())
    assert bool((want == 0).any()) and bool((want > 0).any())  # both sides of the clamp at 0
    assert torch.allclose(got, want, rtol=1e-12, atol=1e-12)
    (got * weights).sum().backward()
    (want * weights).sum().backward()
    assert torch.allclose(sh.grad, sh_ref.grad, rtol=1e-10, atol=1e-12)
    want_dirs = dirs_ref.grad if degree > 0 else torch.zeros_like(dirs)  # degree 0 does not depend on the direction
    assert torch.allclose(dirs.grad, want_dirs, rtol=1e-10, atol=1e-12)
