"""Tiny Gaussian scenes and cameras for tests (deterministic for a seed)."""

from __future__ import annotations

import math

import torch

from ..geometry import look_at
from ..types import Camera, GaussianScene


def random_scene(num: int = 64, sh_degree: int = 0, seed: int = 0, extent: float = 1.0, dtype: torch.dtype = torch.float32) -> GaussianScene:
    """``num`` random Gaussians in a cube of half-size ``extent`` around the origin."""
    g = torch.Generator().manual_seed(seed)
    means = (torch.rand(num, 3, generator=g, dtype=torch.float64) * 2 - 1) * extent
    quats = torch.randn(num, 4, generator=g, dtype=torch.float64)
    quats = quats / quats.norm(dim=-1, keepdim=True)
    scales = torch.exp(torch.rand(num, 3, generator=g, dtype=torch.float64) * 1.5 - 3.0) * extent
    opacities = torch.rand(num, generator=g, dtype=torch.float64) * 0.9 + 0.05
    sh = torch.randn(num, (sh_degree + 1) ** 2, 3, generator=g, dtype=torch.float64) * 0.3
    return GaussianScene(means, quats, scales, opacities, sh).to(dtype=dtype)


def ground_grid_scene(size: int = 24, spacing: float = 0.25, seed: int = 0, dtype: torch.dtype = torch.float32) -> GaussianScene:
    """A ``size x size`` grid of flat Gaussians on z = 0 with a random checker-like colouring."""
    g = torch.Generator().manual_seed(seed)
    coords = (torch.arange(size, dtype=torch.float64) - (size - 1) / 2) * spacing
    gx, gy = torch.meshgrid(coords, coords, indexing="ij")
    n = size * size
    means = torch.stack([gx.reshape(-1), gy.reshape(-1), torch.zeros(n, dtype=torch.float64)], -1)
    quats = torch.tensor([[1.0, 0.0, 0.0, 0.0]], dtype=torch.float64).repeat(n, 1)
    scales = torch.tensor([[0.6 * spacing, 0.6 * spacing, 0.02 * spacing]], dtype=torch.float64).repeat(n, 1)
    opacities = torch.full((n,), 0.9, dtype=torch.float64)
    colours = torch.rand(n, 3, generator=g, dtype=torch.float64)
    sh = ((colours - 0.5) / 0.28209479177387814)[:, None, :]
    return GaussianScene(means, quats, scales, opacities, sh).to(dtype=dtype)


def tiny_camera(width: int = 32, height: int = 24, fov_deg: float = 60.0) -> Camera:
    f = 0.5 * width / math.tan(math.radians(fov_deg) / 2)
    return Camera.from_fxfycxcy(width, height, f, f, width / 2, height / 2)


def nadir_pose(height: float = 3.0, x: float = 0.0, y: float = 0.0) -> torch.Tensor:
    """cam_from_world ``[4, 4]`` of a camera at (x, y, height) looking straight down at z = 0."""
    return look_at(torch.tensor([x, y, height]), torch.tensor([x, y, 0.0]), up=torch.tensor([0.0, 1.0, 0.0]))


def front_pose(distance: float = 4.0) -> torch.Tensor:
    """cam_from_world ``[4, 4]`` of a camera on the -y axis looking at the origin."""
    return look_at(torch.tensor([0.0, -distance, 0.5]), torch.tensor([0.0, 0.0, 0.0]))


def random_views(seed: int) -> tuple[GaussianScene, Camera, torch.Tensor]:
    """A float64 :func:`random_scene` of 120 Gaussians (SH degree ``seed + 1``), a small camera whose
    size and field of view change with ``seed``, and ``[3, 4, 4]`` poses 2.5 from the origin looking
    near it: the shared case of the renderers' batched-pose checks."""
    g = torch.Generator().manual_seed(100 + seed)
    scene = random_scene(120, sh_degree=seed + 1, seed=seed, dtype=torch.float64)
    camera = tiny_camera(24 + 7 * seed, 20 + 5 * seed, fov_deg=40 + 15 * seed)
    centers = torch.randn(3, 3, generator=g, dtype=torch.float64)
    centers = 2.5 * centers / centers.norm(dim=-1, keepdim=True)
    poses = torch.stack([look_at(c, 0.2 * torch.randn(3, generator=g, dtype=torch.float64)) for c in centers])
    return scene, camera, poses
