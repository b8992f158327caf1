"""Coloured point clouds from a render's depth and their reprojection into other cameras."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from lsgsfw.geometry import invert_pose
from lsgsfw.types import Camera, RenderOutput


def backproject_render(render: RenderOutput, camera: Camera, cam_from_world: torch.Tensor, min_alpha: float) -> tuple[torch.Tensor, torch.Tensor]:
    """World points ``[N, 3]`` and colours ``[N, 3]`` of the pixels with alpha >= ``min_alpha``.

    Uses the *expected* depth (z divided by alpha) and pixel centres at +0.5, so empty pixels
    never collapse onto the camera centre.
    """
    depth = render.depth.reshape(camera.height, camera.width).to(torch.float64)
    alpha = render.alpha.reshape(camera.height, camera.width).to(torch.float64)
    rgb = render.rgb.reshape(camera.height, camera.width, 3)
    keep = (alpha >= min_alpha) & (depth > 0) & torch.isfinite(depth)  # [H, W]
    ys, xs = torch.nonzero(keep, as_tuple=True)
    z = depth[ys, xs]
    K = camera.K
    x_cam = (xs.to(torch.float64) + 0.5 - K[0, 2]) / K[0, 0] * z
    y_cam = (ys.to(torch.float64) + 0.5 - K[1, 2]) / K[1, 1] * z
    points_cam = torch.stack([x_cam, y_cam, z], -1)  # [N, 3]
    world_from_cam = invert_pose(cam_from_world.to(torch.float64))
    points = points_cam @ world_from_cam[:3, :3].T + world_from_cam[:3, 3]
    return points, rgb[ys, xs].to(torch.float64)


def reprojection_mse(
    points: torch.Tensor,
    colours: torch.Tensor,
    rotation: torch.Tensor,
    centers: torch.Tensor,
    camera: Camera,
    image: torch.Tensor,
    batch_size: int = 8,
) -> tuple[torch.Tensor, torch.Tensor]:
    """MSE between point colours and ``image`` sampled where the points project, per candidate centre.

    Args:
        points, colours: ``[N, 3]`` world points and their colours.
        rotation: ``[3, 3]`` world-to-camera rotation shared by all candidates.
        centers: ``[S, 3]`` candidate camera centres.
        camera: intrinsics of ``image`` ``[H, W, 3]``.

    Returns:
        (mse ``[S]`` (nan where no point projects inside), number of points inside ``[S]``).
    """
    R = rotation.to(torch.float64)
    K = camera.K
    rotated = points @ R.T  # [N, 3]
    img = image.to(torch.float64).permute(2, 0, 1)[None]  # [1, 3, H, W]
    mses, counts = [], []
    for start in range(0, centers.shape[0], batch_size):
        c = centers[start:start + batch_size]  # [b, 3]
        cam_points = rotated[None] - (c @ R.T)[:, None]  # [b, N, 3]: R (X - c)
        z = cam_points[..., 2]
        in_front = z > 1e-6 * z.abs().max().clamp_min(1e-12)
        z_safe = torch.where(in_front, z, torch.ones_like(z))
        u = K[0, 0] * cam_points[..., 0] / z_safe + K[0, 2]  # continuous coords, pixel centres at +0.5
        v = K[1, 1] * cam_points[..., 1] / z_safe + K[1, 2]
        inside = in_front & (u >= 0) & (u <= camera.width) & (v >= 0) & (v <= camera.height)
        grid = torch.stack([2.0 * u / camera.width - 1.0, 2.0 * v / camera.height - 1.0], -1)  # [b, N, 2]
        sampled = F.grid_sample(img.expand(len(c), -1, -1, -1), grid[:, None], mode="bilinear", padding_mode="border", align_corners=False)
        sampled = sampled[:, :, 0].permute(0, 2, 1)  # [b, N, 3]
        err = ((sampled - colours[None]) ** 2).mean(-1)  # [b, N]
        count = inside.sum(1)
        mse = (err * inside).sum(1) / count.clamp_min(1)
        mses.append(torch.where(count > 0, mse, torch.full_like(mse, float("nan"))))
        counts.append(count)
    return torch.cat(mses), torch.cat(counts)
