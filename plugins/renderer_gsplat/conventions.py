"""How lsgsfw's conventions (DESIGN.md) map onto gsplat's ``rasterization`` arguments and outputs.

Every mapping is made here, once, for both backends (CUDA kernels and the torch reference path),
and each is written down where it is made. Facts about gsplat are from gsplat 1.5.3
(``gsplat/rendering.py``, ``gsplat/cuda/csrc/ProjectionEWA3DGSFused.cu``, ``RasterizeToPixels3DGSFwd.cu``).

Where gsplat's rules and ``renderer=torch``'s differ (measured in the tests against it):

* alpha clamp: gsplat clamps ``alpha = min(0.999, o exp(-sigma))``, renderer=torch at 0.99 (the
  original 3DGS value). They differ only where ``o exp(-sigma) > 0.99``: Gaussians with opacity
  above 0.99, within ``sigma < log(o / 0.99)`` (0.14 sigma for o = 1) of their centre. The value is
  compiled into gsplat's kernels, so it is kept, not patched (clamping the opacities at 0.99
  instead would change every pixel of those Gaussians, not only the few at their centres).
* near plane: gsplat culls ``z < near`` (``z == near`` is kept), renderer=torch ``z <= near``.
* radii: gsplat's CUDA projection tightens each box with the opacity (``sqrt(2 log(255 o))``
  sigmas instead of 3.33); both boxes hold every pixel with alpha >= 1/255, so images agree.

Rules that are the same: fragments below alpha 1/255 are skipped; a fragment that would bring the
transmittance to 1e-4 or below ends the pixel, exclusive of itself; eps2d (0.3 by default) is
added to the 2D covariance; x/z and y/z are clamped in the projection Jacobian at the image edges
plus 0.3 times the half field of view's tangent (``(W - cx) / fx + 0.3 W / (2 fx)`` and the like);
colour = max(SH . basis(mean - camera centre) + 0.5, 0).
"""

from __future__ import annotations

from typing import Any

import torch

from lsgsfw.types import Camera, GaussianScene, RenderOutput

#: gsplat renders colour and, as a 4th channel, the expected depth ``sum w z / sum w`` ("ED")
RENDER_MODE = "RGB+ED"


def viewmats_from_poses(cam_from_world: torch.Tensor) -> torch.Tensor:
    """``[B, 4, 4]`` gsplat ``viewmats`` of ``cam_from_world [B, 4, 4]``: the same matrices.

    gsplat's viewmat is world-to-camera with OpenCV axes (x right, y down, z forward): camera
    coordinates are ``R m + t`` (``_world_to_cam``), depth is camera z, and the SH view direction
    is taken from the camera centre ``inverse(viewmat)[:3, 3] = -R^T t``. That is lsgsfw's
    ``cam_from_world`` as it is, so nothing is transposed or inverted here.
    """
    return cam_from_world


def ks_for(camera: Camera, batch: int, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """``[B, 3, 3]`` gsplat ``Ks``: the camera's K unchanged, once per pose.

    Both use pixel centres at +0.5: gsplat projects a mean to ``u = fx x / z + cx`` and evaluates
    pixel ``(i, j)`` at ``(j + 0.5, i + 0.5)`` (``RasterizeToPixels3DGSFwd.cu``), the same frame
    as lsgsfw's K, where pixel ``(i, j)`` covers ``[j, j + 1) x [i, i + 1)``. (The original 3DGS
    code differs by half a pixel; gsplat and lsgsfw do not.)
    """
    return camera.K.to(device=device, dtype=dtype).expand(batch, 3, 3)


def sh_inputs(scene: GaussianScene, sh_degree: int) -> tuple[torch.Tensor, int]:
    """(``colors [N, K, 3]``, ``sh_degree``) for gsplat: the SH coefficients as lsgsfw stores them.

    lsgsfw's ``sh [N, (d+1)^2, 3]`` (coefficient-major, then RGB, DC first) is gsplat's layout of
    SH ``colors``; gsplat adds 0.5 and clamps at 0 after evaluating them, as lsgsfw's colour
    rule says. ``sh_degree`` -1 means every band the scene has; a larger one is cut to them.
    """
    degree = scene.sh_degree if sh_degree < 0 else min(sh_degree, scene.sh_degree)
    return scene.sh, degree


def backgrounds_for(background: torch.Tensor, batch: int) -> torch.Tensor:
    """``[B, 3]`` gsplat ``backgrounds`` of lsgsfw's ``[3]`` background: ``rgb = sum w c + T bg``
    in both, and gsplat gives the depth channel a background of 0 (so empty pixels have depth 0)."""
    return background.reshape(1, 3).expand(batch, 3)


def rasterization_arguments(
    scene: GaussianScene,
    camera: Camera,
    cam_from_world: torch.Tensor,  # [B, 4, 4], on the scene's device and in the render dtype
    background: torch.Tensor,  # [3]
    cfg: Any,  # GsplatRendererConfig
) -> dict[str, Any]:
    """The keyword arguments of ``gsplat.rasterization`` (and of the torch reference path) for one render."""
    batch = cam_from_world.shape[0]
    colors, degree = sh_inputs(scene, cfg.sh_degree)
    return dict(
        means=scene.means,  # [N, 3]
        quats=scene.quats,  # [N, 4] wxyz in both; gsplat normalises them again
        scales=scene.scales,  # [N, 3] activated (exp of the PLY values), as gsplat expects
        opacities=scene.opacities,  # [N] activated (sigmoid of the PLY values), as gsplat expects
        colors=colors,
        viewmats=viewmats_from_poses(cam_from_world),
        Ks=ks_for(camera, batch, cam_from_world.dtype, cam_from_world.device),
        width=camera.width,
        height=camera.height,
        near_plane=cfg.near,
        far_plane=cfg.far,
        eps2d=cfg.eps2d,
        sh_degree=degree,
        tile_size=cfg.tile_size,
        backgrounds=backgrounds_for(background, batch),
        render_mode=RENDER_MODE,
        rasterize_mode="antialiased" if cfg.antialiased else "classic",
    )


def render_output(render_colors: torch.Tensor, render_alphas: torch.Tensor, batch_shape: tuple, num_visible: int) -> RenderOutput:
    """lsgsfw's RenderOutput of gsplat's ``render_colors [B, H, W, 4]`` and ``render_alphas [B, H, W, 1]``.

    gsplat's "ED" channel is the accumulated depth ``sum w z`` divided by ``alpha.clamp(min=1e-10)``:
    lsgsfw's expected depth. Where nothing was drawn the accumulated depth and alpha are both 0, so
    the depth is 0 as lsgsfw's convention says (gsplat's "D" mode would be the accumulated depth,
    which the authors' code back-projected: DESIGN.md, "Depth").
    """
    H, W = render_colors.shape[-3:-1]
    return RenderOutput(
        rgb=render_colors[..., :3].reshape(*batch_shape, H, W, 3),
        depth=render_colors[..., 3].reshape(*batch_shape, H, W),
        alpha=render_alphas[..., 0].reshape(*batch_shape, H, W),
        num_visible=num_visible,
    )


def visible_count(meta: dict[str, Any]) -> int:
    """(pose, Gaussian) pairs that survived gsplat's culling, from its ``meta`` (packed or not)."""
    if meta.get("gaussian_ids") is not None:  # packed: one row per visible pair
        return int(meta["gaussian_ids"].shape[0])
    return int((meta["radii"] > 0).all(-1).sum())
