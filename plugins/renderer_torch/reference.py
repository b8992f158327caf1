"""Slow, obviously correct reference 3DGS renderer: the test oracle of the tile rasterizer.

No culling beyond the near/far test, no tiles, no extents: every Gaussian is evaluated at every
pixel and composited in a plain loop over the Gaussians sorted by depth, with the per-pixel
early stop written out as in the CUDA rasterizer. Each step follows the textbook formulas
(explicit Jacobian, ``torch.linalg.inv``) rather than the fast path's closed forms. Differentiable.
"""

from __future__ import annotations

import torch

from lsgsfw.geometry import camera_center, quat_to_rotmat
from lsgsfw.types import Camera, GaussianScene, RenderOutput

from .sh import sh_to_color


def reference_render(
    scene: GaussianScene,
    camera: Camera,
    cam_from_world: torch.Tensor,
    background: torch.Tensor | None = None,
    near: float = 0.01,
    far: float = 1e10,
    eps2d: float = 0.3,
    antialiased: bool = False,
    sh_degree: int = -1,
) -> RenderOutput:
    """Render ``cam_from_world`` ``[4, 4]`` or ``[B, 4, 4]``; same contract as ``TorchRenderer.render``."""
    if cam_from_world.ndim == 3:
        outs = [reference_render(scene, camera, p, background, near, far, eps2d, antialiased, sh_degree) for p in cam_from_world]
        return RenderOutput(
            torch.stack([o.rgb for o in outs]), torch.stack([o.depth for o in outs]),
            torch.stack([o.alpha for o in outs]), sum(o.num_visible for o in outs),
        )
    if sh_degree >= 0:
        scene = scene.with_sh_degree(sh_degree)
    dtype = scene.dtype
    pose = cam_from_world.to(dtype)
    K = camera.K.to(dtype)
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    W, H = camera.width, camera.height
    bg = torch.zeros(3, dtype=dtype) if background is None else torch.as_tensor(background).to(dtype)

    R, t = pose[:3, :3], pose[:3, 3]
    p_cam = scene.means @ R.T + t  # [N, 3]
    z = p_cam[:, 2]
    keep = (z > near) & (z < far)
    idx = keep.nonzero()[:, 0]
    idx = idx[torch.argsort(z[idx], stable=True)]  # front to back

    tan_fovx, tan_fovy = 0.5 * W / fx, 0.5 * H / fy
    ys, xs = torch.meshgrid(torch.arange(H, dtype=dtype) + 0.5, torch.arange(W, dtype=dtype) + 0.5, indexing="ij")
    pix = torch.stack([xs, ys], -1)  # [H, W, 2] pixel centres

    color_acc = torch.zeros(H, W, 3, dtype=dtype)
    depth_acc = torch.zeros(H, W, dtype=dtype)
    T = torch.ones(H, W, dtype=dtype)
    done = torch.zeros(H, W, dtype=torch.bool)
    center = camera_center(pose)
    for i in idx.tolist():
        x, y, zi = p_cam[i]
        # Jacobian of the perspective projection at the clamped point (gsplat's limits)
        tx = zi * torch.clamp(x / zi, -(cx / fx + 0.3 * tan_fovx), (W - cx) / fx + 0.3 * tan_fovx)
        ty = zi * torch.clamp(y / zi, -(cy / fy + 0.3 * tan_fovy), (H - cy) / fy + 0.3 * tan_fovy)
        J = torch.zeros(2, 3, dtype=dtype)
        J[0, 0] = fx / zi
        J[0, 2] = -fx * tx / zi**2
        J[1, 1] = fy / zi
        J[1, 2] = -fy * ty / zi**2
        rot = quat_to_rotmat(scene.quats[i])
        S = torch.diag(scene.scales[i])
        cov3d = rot @ S @ S @ rot.T
        cov2d = J @ R @ cov3d @ R.T @ J.T
        cov2d_blur = cov2d + eps2d * torch.eye(2, dtype=dtype)
        if torch.linalg.det(cov2d_blur) <= 0:
            continue
        opacity = scene.opacities[i]
        if antialiased:
            opacity = opacity * torch.sqrt(torch.clamp(torch.linalg.det(cov2d) / torch.linalg.det(cov2d_blur), min=0))
        mean2d = torch.stack([fx * x / zi + cx, fy * y / zi + cy])
        d = pix - mean2d  # [H, W, 2]
        power = 0.5 * torch.einsum("hwi,ij,hwj->hw", d, torch.linalg.inv(cov2d_blur), d)
        alpha = torch.clamp(opacity * torch.exp(-power), max=0.99)
        use = (~done) & (power >= 0) & (alpha >= 1.0 / 255.0)
        next_T = T * (1 - alpha)
        stop = use & (next_T <= 1e-4)
        done = done | stop
        use = use & ~stop
        weight = torch.where(use, alpha * T, torch.zeros_like(T))
        color = sh_to_color(scene.sh[i], scene.means[i] - center)  # [3]
        color_acc = color_acc + weight[..., None] * color
        depth_acc = depth_acc + weight * zi
        T = torch.where(use, next_T, T)
    alpha_out = 1 - T
    rgb = color_acc + T[..., None] * bg
    has = alpha_out > 1e-6
    depth = torch.where(has, depth_acc / torch.where(has, alpha_out, torch.ones_like(alpha_out)), torch.zeros_like(alpha_out))
    return RenderOutput(rgb, depth, alpha_out, int(idx.numel()))
