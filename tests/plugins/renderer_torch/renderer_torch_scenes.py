"""Hard scenes for the renderer tests, built in camera coordinates and moved to the world."""

from __future__ import annotations

import dataclasses

import torch

from lsgsfw.geometry import look_at
from lsgsfw.types import Camera, GaussianScene


def edge_case_scene(seed: int = 0, sh_degree: int = 2, near: float = 0.01, near_plane: bool = True) -> tuple[GaussianScene, torch.Tensor]:
    """A float64 scene with Gaussians behind the camera, straddling the near plane, partly off
    screen, very large on screen, very thin and with zero opacity, and a pose that sees it.

    ``near_plane=False`` leaves out the Gaussians at the near plane: they cover the screen with
    ellipses whose size varies as 1/z^2, too stiff for finite differences.
    Returns (scene, cam_from_world [4, 4]); the camera is ``edge_case_camera()``.
    """
    g = torch.Generator().manual_seed(seed)
    dt = torch.float64

    def rand(*shape):
        return torch.rand(*shape, generator=g, dtype=dt)

    groups = []

    def add(cam_points, scales, opacities):
        groups.append((cam_points, scales, opacities))

    # distinct depths everywhere: the depth order of equal-depth Gaussians flips under any perturbation
    n = 40  # ordinary Gaussians in front of the camera
    add(torch.stack([(rand(n) - 0.5) * 3, (rand(n) - 0.5) * 2.2, 2 + rand(n) * 3], -1), torch.exp(rand(n, 3) * 1.5 - 3.2), 0.05 + 0.9 * rand(n))
    add(torch.stack([(rand(6) - 0.5) * 2, (rand(6) - 0.5) * 2, -0.5 - rand(6)], -1), torch.full((6, 3), 0.3, dtype=dt), torch.full((6,), 0.9, dtype=dt))  # behind
    if near_plane:
        add(torch.tensor([[0.1, 0.0, near * 0.5], [-0.1, 0.05, near * 2.0], [0.0, 0.1, near * 1.01]], dtype=dt), torch.full((3, 3), 0.05, dtype=dt), torch.full((3,), 0.8, dtype=dt))  # near plane
    add(torch.tensor([[2.2, 0.0, 3.1], [-2.3, 0.5, 2.9], [0.0, 1.9, 3.5], [0.3, -1.8, 2.6], [6.0, 0.0, 2.05]], dtype=dt), torch.full((5, 3), 0.4, dtype=dt), torch.full((5,), 0.7, dtype=dt))  # partly off screen
    add(torch.tensor([[0.05, -0.05, 0.6]], dtype=dt), torch.tensor([[0.5, 0.3, 0.4]], dtype=dt), torch.tensor([0.3], dtype=dt))  # very large on screen
    add(torch.tensor([[0.3, 0.2, 2.45], [-0.4, -0.2, 3.25]], dtype=dt), torch.tensor([[0.6, 1e-4, 1e-4], [1e-5, 0.5, 0.02]], dtype=dt), torch.tensor([0.9, 0.95], dtype=dt))  # very thin
    add(torch.tensor([[0.0, 0.0, 2.15], [0.2, 0.1, 2.2]], dtype=dt), torch.full((2, 3), 0.3, dtype=dt), torch.tensor([0.0, 1e-3], dtype=dt))  # zero / invisible opacity
    # an opaque stack that drives the transmittance below 1e-4 (early termination)
    add(torch.stack([torch.full((12,), -0.5, dtype=dt), torch.full((12,), 0.4, dtype=dt), 4.0 + 0.1 * torch.arange(12, dtype=dt)], -1), torch.full((12, 3), 0.25, dtype=dt), torch.full((12,), 0.97, dtype=dt))

    cam_points = torch.cat([grp[0] for grp in groups])
    scales = torch.cat([grp[1] for grp in groups])
    opacities = torch.cat([grp[2] for grp in groups])
    num = cam_points.shape[0]
    cam_from_world = look_at(torch.tensor([0.3, -4.0, 1.0]), torch.tensor([0.0, 0.0, 0.2]))
    R, t = cam_from_world[:3, :3], cam_from_world[:3, 3]
    means = (cam_points - t) @ R  # R^T (p - t)
    quats = torch.randn(num, 4, generator=g, dtype=dt)
    quats = quats / quats.norm(dim=-1, keepdim=True)
    sh = torch.randn(num, (sh_degree + 1) ** 2, 3, generator=g, dtype=dt) * 0.4
    return GaussianScene(means, quats, scales, opacities, sh), cam_from_world


def saturated_edge_case_scene(seed: int = 0, sh_degree: int = 2) -> tuple[GaussianScene, torch.Tensor]:
    """:func:`edge_case_scene` with every third Gaussian fully opaque: near their centres alpha
    reaches the 0.99 clamp. Returns (scene, cam_from_world [4, 4])."""
    scene, cam_from_world = edge_case_scene(seed=seed, sh_degree=sh_degree)
    opaque = torch.arange(len(scene.opacities)) % 3 == 0
    opacities = torch.where(opaque, torch.ones_like(scene.opacities), scene.opacities)
    return dataclasses.replace(scene, opacities=opacities), cam_from_world


def edge_case_camera() -> Camera:
    """37 x 29 (not a tile multiple), fx != fy, principal point off centre."""
    return Camera.from_fxfycxcy(37, 29, 30.0, 27.0, 17.0, 15.5)



def make_weights(camera, batch=(), seed=0):
    """Random weights of rgb ``[*batch, H, W, 3]``, depth and alpha ``[*batch, H, W]``."""
    g = torch.Generator().manual_seed(seed)
    H, W = camera.height, camera.width
    return (
        torch.rand(*batch, H, W, 3, generator=g, dtype=torch.float64),
        0.1 * torch.rand(*batch, H, W, generator=g, dtype=torch.float64),
        torch.rand(*batch, H, W, generator=g, dtype=torch.float64),
    )


def weighted_loss(out, weights):
    """A scalar that depends on every output (random weights, so no gradient cancels)."""
    w_rgb, w_depth, w_alpha = weights
    return (out.rgb * w_rgb).sum() + (out.depth * w_depth).sum() + (out.alpha * w_alpha).sum()


FD_STEP = 1e-7  # small: 3DGS is discontinuous where a fragment crosses the 1/255 cut-off


def assert_gaussian_gradient_matches_finite_differences(renderer, param: str, directions: int) -> None:
    """The autograd gradient of :func:`weighted_loss` with respect to the Gaussian field ``param`` of
    the edge-case scene agrees with central differences along ``directions`` random directions."""
    scene, pose = edge_case_scene(seed=7, sh_degree=3, near_plane=False)
    camera = edge_case_camera()
    weights = make_weights(camera, seed=1)
    value = getattr(scene, param).clone().requires_grad_(True)

    def loss(v: torch.Tensor) -> torch.Tensor:
        return weighted_loss(renderer.render(dataclasses.replace(scene, **{param: v}), camera, pose), weights)

    loss(value).backward()
    g = torch.Generator().manual_seed(11)
    for _ in range(directions):
        direction = torch.randn(value.shape, generator=g, dtype=torch.float64)
        with torch.no_grad():
            numeric = (loss(value + FD_STEP * direction) - loss(value - FD_STEP * direction)) / (2 * FD_STEP)
        analytic = (value.grad * direction).sum()
        assert torch.allclose(analytic, numeric, rtol=1e-4, atol=1e-6), (param, analytic, numeric)
