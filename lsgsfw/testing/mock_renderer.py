"""A test double for the Renderer interface: an analytic textured ground plane.

The "map" is the plane z = 0 with a smooth multi-frequency texture; each pixel's ray is
intersected with the plane in closed form, so a render costs milliseconds and is differentiable
with respect to the pose. It ignores the GaussianScene it is given (it is a mock, not a 3DGS
renderer) and exists so that searchers, refiners and the pipeline can be unit-tested without a
real renderer.
"""

from __future__ import annotations

import math

import torch

from ..interfaces import Renderer
from ..types import Camera, GaussianScene, RenderOutput


def plane_texture(x: torch.Tensor, y: torch.Tensor, detail: bool = False) -> torch.Tensor:
    """RGB ``[..., 3]`` in [0, 1] of the mock ground at world coordinates ``x, y`` ``[...]``.

    The smooth base texture gives photometric losses a wide basin. ``detail`` adds products of
    higher-frequency waves: blob- and corner-like structure that feature detectors (SIFT) need.
    """
    r = 0.5 + 0.25 * torch.sin(0.9 * x + 0.3) * torch.cos(0.7 * y) + 0.2 * torch.sin(2.3 * x + 1.7 * y)
    g = 0.5 + 0.3 * torch.cos(0.5 * x - 1.1 * y + 0.5) + 0.15 * torch.sin(3.1 * y)
    b = 0.5 + 0.25 * torch.sin(1.3 * x * 0.8 + 0.4 * y) * torch.sin(0.6 * y + 2.0) + 0.15 * torch.cos(2.7 * x)
    if detail:
        waves = torch.sin(7.0 * x + 0.5) * torch.cos(6.0 * y - 0.3) + 0.6 * torch.sin(4.3 * x - 5.1 * y) * torch.cos(3.7 * x + 2.9 * y)
        r, g, b = 0.8 * r + 0.1 + 0.15 * waves, 0.8 * g + 0.1 + 0.12 * waves, 0.8 * b + 0.1 - 0.1 * waves
    return torch.stack([r, g, b], dim=-1).clamp(0.0, 1.0)


class MockRenderer(Renderer):
    """Renders the textured plane z = 0 (see module doc); depth is the ray's z in the camera.

    Pixels whose ray misses the plane (or hits it behind the camera) get alpha 0, depth 0 and
    the background colour.
    """

    def __init__(self, extent: float = math.inf, detail: bool = False) -> None:
        self.extent = extent  # |x|, |y| beyond this are empty (alpha 0)
        self.detail = detail  # high-frequency texture for feature-based components
        self.calls = 0

    def render(
        self,
        scene: GaussianScene | None,
        camera: Camera,
        cam_from_world: torch.Tensor,
        background: torch.Tensor | None = None,
    ) -> RenderOutput:
        self.calls += 1
        dtype = cam_from_world.dtype
        poses = cam_from_world.reshape(-1, 4, 4)
        K = camera.K.to(dtype)
        ys, xs = torch.meshgrid(
            torch.arange(camera.height, dtype=dtype) + 0.5, torch.arange(camera.width, dtype=dtype) + 0.5, indexing="ij"
        )
        rays_cam = torch.stack([(xs - K[0, 2]) / K[0, 0], (ys - K[1, 2]) / K[1, 1], torch.ones_like(xs)], -1)  # [H, W, 3]
        R = poses[:, :3, :3]  # [B, 3, 3]
        t = poses[:, :3, 3]
        center = -(R.transpose(1, 2) @ t[..., None])[..., 0]  # [B, 3]
        rays_world = torch.einsum("bji,hwj->bhwi", R, rays_cam)  # R^T d: [B, H, W, 3]
        dz = rays_world[..., 2]
        safe_dz = torch.where(dz.abs() < 1e-12, torch.full_like(dz, 1e-12), dz)
        s = -center[:, None, None, 2] / safe_dz  # ray parameter = camera z of the hit (rays have z_cam = 1)
        hit = center[:, None, None, :] + s[..., None] * rays_world
        valid = (s > 0) & (hit[..., 0].abs() <= self.extent) & (hit[..., 1].abs() <= self.extent)
        alpha = valid.to(dtype)
        bg = torch.zeros(3, dtype=dtype) if background is None else background.to(dtype)
        rgb = torch.where(valid[..., None], plane_texture(hit[..., 0], hit[..., 1], self.detail), bg)
        depth = torch.where(valid, s, torch.zeros_like(s))
        shape = cam_from_world.shape[:-2]
        return RenderOutput(
            rgb=rgb.reshape(*shape, camera.height, camera.width, 3),
            depth=depth.reshape(*shape, camera.height, camera.width),
            alpha=alpha.reshape(*shape, camera.height, camera.width),
            num_visible=0,
        )
