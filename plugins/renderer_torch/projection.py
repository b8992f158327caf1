"""Frustum culling and EWA projection of 3D Gaussians to screen-space ellipses.

Two passes, so that the cost scales with the *visible* Gaussians and not with the map size:

1. :func:`cull` — gradient-free, a few flops per Gaussian and pose, with a conservative screen
   radius bound; keeps the (pose, Gaussian) pairs that may touch the image.
2. :func:`project` — the differentiable 3DGS projection of the surviving pairs (cov2d = J W S W^T J^T
   with the x/z, y/z clamp, low-pass, opacity-tightened extents) and the exact culling.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from .composite import ALPHA_MIN  # culling drops what compositing would skip
from .ewa import ProjectRows
from .sh import ShColorRows

EXTENT_MAX_SIGMA = math.sqrt(2.0 * math.log(255.0))  # extent where opacity 1 falls to 1/255 (3.33 sigma)


@dataclass
class Intrinsics:
    """Pinhole intrinsics and the clamp limits of x/z, y/z used in the projection Jacobian."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    @property
    def limits(self) -> tuple[float, float, float, float]:
        """(x/z max, x/z min, y/z max, y/z min): 1.3x the half-FOV, accounting for the principal point."""
        tan_fovx = 0.5 * self.width / self.fx
        tan_fovy = 0.5 * self.height / self.fy
        return (
            (self.width - self.cx) / self.fx + 0.3 * tan_fovx,
            -(self.cx / self.fx + 0.3 * tan_fovx),
            (self.height - self.cy) / self.fy + 0.3 * tan_fovy,
            -(self.cy / self.fy + 0.3 * tan_fovy),
        )


@dataclass
class ProjectedGaussians:
    """Screen-space Gaussians, one row per visible (pose, Gaussian) pair ``M``.

    Attributes:
        pose_index, gaussian_index: ``[M]`` long.
        means2d: ``[M, 2]`` pixel coordinates of the projected means.
        conics: ``[M, 3]`` (a, b, c) of the inverse 2D covariance [[a, b], [b, c]].
        depths: ``[M]`` camera z of the means.
        opacities: ``[M]`` (times the antialiasing compensation when enabled).
        colors: ``[M, 3]`` SH colour seen from the pose's camera centre.
        extents: ``[M, 2]`` half sizes in pixels of the box where alpha >= 1/255 (no gradient).

    :func:`project` stores the ``[M, k]`` fields attribute-major (each is the transpose of a
    contiguous ``[k, M]`` tensor): ``field.t()`` gives contiguous rows at no cost.
    """

    pose_index: torch.Tensor
    gaussian_index: torch.Tensor
    means2d: torch.Tensor
    conics: torch.Tensor
    depths: torch.Tensor
    opacities: torch.Tensor
    colors: torch.Tensor
    extents: torch.Tensor

    def __len__(self) -> int:
        return int(self.depths.shape[0])


def screen_reach_bounds(intr: Intrinsics, eps2d: float) -> tuple[float, float, float]:
    """(gain_x, gain_y, slack): a Gaussian of 3D reach ``r`` (3.33 x its largest scale) at depth
    ``z`` reaches at most ``gain r / z + slack`` pixels from its projected centre."""
    lx_max, lx_min, ly_max, ly_min = intr.limits
    gain_x = intr.fx * math.sqrt(1.0 + max(lx_max, -lx_min) ** 2)
    gain_y = intr.fy * math.sqrt(1.0 + max(ly_max, -ly_min) ** 2)
    return gain_x, gain_y, EXTENT_MAX_SIGMA * math.sqrt(eps2d) + 1.0


def max_reach(scales: torch.Tensor) -> torch.Tensor:
    """``[N]`` 3D reach of each Gaussian, 3.33 times its largest scale (``scales [N, 3]``)."""
    # the maximum of the three columns: 2x faster than amax(-1)
    return EXTENT_MAX_SIGMA * torch.maximum(torch.maximum(scales[:, 0], scales[:, 1]), scales[:, 2])


def camera_rows(points: torch.Tensor, cam_from_world: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Camera coordinates x, y, z ``[B, n]`` of ``points [n, 3]`` under the poses ``[B, 4, 4]``, as
    three products (contiguous rows, unlike the columns of ``[B, n, 3]``)."""
    R = cam_from_world[:, :3, :3].to(points.dtype)
    t = cam_from_world[:, :3, 3].to(points.dtype)
    points_t = points.t()
    return tuple(torch.addmm(t[:, i : i + 1], R[:, i], points_t) for i in range(3))


def within_screen_band(
    u: torch.Tensor, z: torch.Tensor, focal: float, principal: float, size: int, slack: float, allowance: torch.Tensor
) -> torch.Tensor:
    """``|focal u + (principal - size/2) z| < (size/2 + slack) z + allowance``: the projection of a
    point at camera coordinate ``u`` (x or y) and depth ``z > 0`` lies within ``slack + allowance / z``
    pixels of the image along that axis (no division). Overwrites ``u``."""
    half = 0.5 * size
    return u.mul_(focal).add_(z, alpha=principal - half).abs_() < z * (half + slack) + allowance


@torch.no_grad()
def cull(
    means: torch.Tensor,  # [N, 3]
    scales: torch.Tensor,  # [N, 3]
    opacities: torch.Tensor,  # [N]
    cam_from_world: torch.Tensor,  # [B, 4, 4]
    intr: Intrinsics,
    near: float,
    far: float,
    eps2d: float,
    chunk: int,
) -> tuple[torch.Tensor, torch.Tensor]:
    """(pose_index, gaussian_index) ``[M0]`` of pairs that may be visible (a superset of the visible ones).

    The screen half-extent of a Gaussian is at most ``3.33 (|J_row| max_scale + sqrt(eps2d))`` with
    ``|J_row| <= f / z * sqrt(1 + lim^2)``, so pairs whose centre is farther than that outside the
    image cannot touch it.
    """
    gain_x, gain_y, slack = screen_reach_bounds(intr, eps2d)
    pose_idx, gauss_idx = [], []
    for start in range(0, means.shape[0], chunk):
        x, y, z = camera_rows(means[start : start + chunk], cam_from_world)
        ok = (z > near) & (z < far) & (opacities[start : start + chunk] >= ALPHA_MIN)[None]
        reach = max_reach(scales[start : start + chunk])[None]  # [1, n]
        # |u - W/2| < W/2 + r with u = fx x / z + cx and r = gain reach / z + slack, times z > 0
        ok &= within_screen_band(x, z, intr.fx, intr.cx, intr.width, slack, gain_x * reach)
        ok &= within_screen_band(y, z, intr.fy, intr.cy, intr.height, slack, gain_y * reach)
        b, n = ok.nonzero(as_tuple=True)
        pose_idx.append(b)
        gauss_idx.append(n + start)
    if not pose_idx:
        empty = torch.zeros(0, dtype=torch.long, device=means.device)
        return empty, empty
    return torch.cat(pose_idx), torch.cat(gauss_idx)


def _gather_rows(table: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """``[k, M]`` contiguous rows of ``table [N, k]`` at ``index [M]``. Gathering whole ``[k]``
    records and transposing the few selected ones is 6x faster for a 1M-row table than gathering
    from ``table.t()``, which first copies the whole table."""
    return table.index_select(0, index).t().contiguous()


def _per_pair(pose_rows: torch.Tensor, pose_index: torch.Tensor) -> torch.Tensor:
    """``[k, M]``: the column ``pose_index`` of ``pose_rows [k, B]`` for every pair. One pose is
    broadcast, not gathered: the gradient is then a sum, not a scatter-add of all M rows into one."""
    if pose_rows.shape[1] == 1:
        return pose_rows.expand(-1, pose_index.shape[0])
    return pose_rows.index_select(1, pose_index)


def project(
    means: torch.Tensor,  # [N, 3]
    quats: torch.Tensor,  # [N, 4]
    scales: torch.Tensor,  # [N, 3]
    opacities: torch.Tensor,  # [N]
    sh: torch.Tensor,  # [N, K, 3]
    cam_from_world: torch.Tensor,  # [B, 4, 4]
    intr: Intrinsics,
    pose_index: torch.Tensor,  # [M0]
    gaussian_index: torch.Tensor,  # [M0]
    near: float,
    far: float,
    eps2d: float,
    antialiased: bool,
) -> ProjectedGaussians:
    """Differentiable projection of the candidate pairs; drops those that do not touch the image.

    The work runs attribute-major (``[components, M]`` rows, see :class:`ProjectRows`); the
    returned ``[M, k]`` fields are transposed views of those rows.
    """
    # pose and Gaussian components as rows, gathered per pair
    rotations = _per_pair(cam_from_world[:, :3, :3].reshape(-1, 9).t(), pose_index)  # [9, M]
    translations = _per_pair(cam_from_world[:, :3, 3].t(), pose_index)  # [3, M]
    mean = _gather_rows(means, gaussian_index)  # [3, M]
    means2d, conics, depths, opac, cov_diag, ok = ProjectRows.apply(
        mean, _gather_rows(quats, gaussian_index), _gather_rows(scales, gaussian_index),
        opacities.index_select(0, gaussian_index), rotations, translations,
        (intr.fx, intr.fy, intr.cx, intr.cy), intr.limits, near, far, eps2d, antialiased,
    )
    with torch.no_grad():
        # alpha >= 1/255 inside the ellipse d^T S^-1 d <= 2 log(255 o); its bounding box:
        r2 = 2.0 * torch.log((opac * 255.0).clamp_min(1.0))
        ext = (r2 * cov_diag.clamp_min(0)).sqrt()  # [2, M]
        u, v = means2d
        visible = (
            ok & (opac >= ALPHA_MIN)
            & (u + ext[0] >= 0.5) & (u - ext[0] <= intr.width - 0.5)
            & (v + ext[1] >= 0.5) & (v - ext[1] <= intr.height - 0.5)
        )
        keep = visible.nonzero()[:, 0]
    centers = -(cam_from_world[:, :3, :3].transpose(1, 2) @ cam_from_world[:, :3, 3:])[..., 0]  # [B, 3] camera centres
    kept_gaussians, kept_poses = gaussian_index[keep], pose_index[keep]
    view_dirs = mean.index_select(1, keep) - centers.t().index_select(1, kept_poses)  # [3, K]
    colors = ShColorRows.apply(sh.index_select(0, kept_gaussians), view_dirs)  # [3, K]
    return ProjectedGaussians(
        pose_index=kept_poses,
        gaussian_index=kept_gaussians,
        means2d=means2d.index_select(1, keep).t(),
        conics=conics.index_select(1, keep).t(),
        depths=depths.index_select(0, keep),
        opacities=opac.index_select(0, keep),
        colors=colors.t(),
        extents=ext.index_select(1, keep).t(),
    )
