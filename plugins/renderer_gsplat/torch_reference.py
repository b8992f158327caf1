"""The CPU check path of ``renderer=gsplat``: gsplat's ``rasterization`` rebuilt from its PyTorch twins.

Slow and for checks only (tests, CI, machines without CUDA): every Gaussian is projected for every
pose, compositing runs as dense ``[tiles, pixels, slots]`` blocks. It takes the keyword arguments
that :func:`conventions.rasterization_arguments` builds for ``gsplat.rasterization``, so the
CUDA path and this one receive the same mapped inputs; what the tests check on this path (the
conventions, against ``renderer=torch`` and the reference oracle) is what the CUDA path is given.

The steps, as in ``gsplat.rendering.rasterization`` (non-packed):

1. covariances from quaternions and scales, projection, near/far and eps2d, the antialiasing
   compensation: gsplat's own ``_torch_impl._quat_scale_to_covar_preci`` and ``_fully_fused_projection``;
2. colours: gsplat's ``_torch_impl._spherical_harmonics`` at ``mean - camera centre``, ``+ 0.5``,
   clamped at 0; the depth ``z`` appended as a 4th channel ("RGB+ED");
3. tile intersection (:mod:`.tiles`, checked against gsplat's ``_isect_tiles``) and gsplat's own
   ``_isect_offset_encode``;
4. compositing (:mod:`.composite`, the twin of the CUDA forward kernel), then the expected depth
   ``accumulated depth / alpha.clamp(min=1e-10)`` as gsplat's "ED" mode does.
"""

from __future__ import annotations

import math
from typing import Any

import torch

from .composite import rasterize_to_pixels
from .tiles import isect_tiles


def rasterization(
    means: torch.Tensor,  # [N, 3]
    quats: torch.Tensor,  # [N, 4]
    scales: torch.Tensor,  # [N, 3]
    opacities: torch.Tensor,  # [N]
    colors: torch.Tensor,  # [N, K, 3] SH coefficients
    viewmats: torch.Tensor,  # [C, 4, 4]
    Ks: torch.Tensor,  # [C, 3, 3]
    width: int,
    height: int,
    near_plane: float,
    far_plane: float,
    eps2d: float,
    sh_degree: int,
    tile_size: int,
    backgrounds: torch.Tensor,  # [C, 3]
    render_mode: str,
    rasterize_mode: str,
) -> tuple[torch.Tensor, torch.Tensor, dict[str, Any]]:
    """(``render_colors [C, H, W, 4]``, ``render_alphas [C, H, W, 1]``, ``meta``) as ``gsplat.rasterization``
    returns them for ``render_mode="RGB+ED"`` (the only mode lsgsfw uses) and SH colours."""
    from gsplat.cuda._torch_impl import (
        _fully_fused_projection,
        _isect_offset_encode,
        _quat_scale_to_covar_preci,
        _spherical_harmonics,
    )

    if render_mode != "RGB+ED":
        raise ValueError(f"the gsplat torch reference path renders RGB+ED only, got render_mode={render_mode!r}")
    C = viewmats.shape[0]
    covars, _ = _quat_scale_to_covar_preci(quats, scales, compute_covar=True, compute_preci=False, triu=False)
    radii, means2d, depths, conics, compensations = _fully_fused_projection(
        means, covars, viewmats, Ks, width, height, eps2d=eps2d, near_plane=near_plane, far_plane=far_plane,
        calc_compensations=rasterize_mode == "antialiased",
    )  # [C, N, 2] int, [C, N, 2], [C, N], [C, N, 3], [C, N] or None
    opac = opacities[None].expand(C, -1)
    if compensations is not None:
        opac = opac * compensations
    centres = torch.inverse(viewmats)[:, :3, 3]  # [C, 3] camera centres, as gsplat takes them
    dirs = means[None] - centres[:, None]  # [C, N, 3]
    rgb = _spherical_harmonics(sh_degree, dirs, colors[None].expand(C, -1, -1, -1))
    features = torch.cat([torch.clamp_min(rgb + 0.5, 0.0), depths[..., None]], -1)  # [C, N, 4]
    backgrounds = torch.cat([backgrounds, backgrounds.new_zeros(C, 1)], -1)  # depth background 0

    tile_width, tile_height = math.ceil(width / tile_size), math.ceil(height / tile_size)
    _, isect_ids, flatten_ids = isect_tiles(means2d, radii, depths, tile_size, tile_width, tile_height)
    isect_offsets = _isect_offset_encode(isect_ids, C, tile_width, tile_height)  # [C, tile_height, tile_width]
    render_colors, render_alphas = rasterize_to_pixels(
        means2d, conics, features, opac, width, height, tile_size, isect_offsets, flatten_ids, backgrounds,
    )
    expected_depth = render_colors[..., 3:] / render_alphas.clamp(min=1e-10)
    render_colors = torch.cat([render_colors[..., :3], expected_depth], -1)
    return render_colors, render_alphas, {"radii": radii, "gaussian_ids": None}
