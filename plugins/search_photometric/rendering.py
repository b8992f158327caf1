"""Batched, chunked, gradient-free rendering of candidate poses."""

from __future__ import annotations

import torch

from lsgsfw.imaging import scale_image_and_camera
from lsgsfw.interfaces import Renderer
from lsgsfw.types import Camera, GaussianScene, SearchProblem

from .losses import l1_per_candidate


def render_losses(
    renderer: Renderer,
    scene: GaussianScene,
    camera: Camera,
    cam_from_world: torch.Tensor,
    query: torch.Tensor,
    batch_size: int,
    min_alpha: float = 0.0,
) -> tuple[torch.Tensor, torch.Tensor]:
    """L1 losses of the renders at ``cam_from_world`` ``[S, 4, 4]`` against ``query`` ``[H, W, 3]``.

    Renders ``batch_size`` poses per call (the renderer batches over poses), so memory stays
    bounded for any S.

    Returns:
        (selection losses ``[S]`` honouring ``min_alpha``, plain full-image L1 ``[S]``), float64.
    """
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    render_dtype = scene.dtype if scene is not None else torch.float32
    query = query.to(render_dtype)
    selection, plain = [], []
    with torch.no_grad():
        for start in range(0, cam_from_world.shape[0], batch_size):
            poses = cam_from_world[start:start + batch_size].to(render_dtype)  # [b, 4, 4]
            out = renderer.render(scene, camera, poses)
            rgb = out.rgb.reshape(poses.shape[0], camera.height, camera.width, 3)
            alpha = out.alpha.reshape(poses.shape[0], camera.height, camera.width)
            plain.append(l1_per_candidate(rgb, query))
            selection.append(l1_per_candidate(rgb, query, alpha, min_alpha) if min_alpha > 0 else plain[-1])
    return torch.cat(selection).double(), torch.cat(plain).double()


def search_resolution(cfg, problem: SearchProblem) -> tuple[torch.Tensor, Camera]:
    """The query ``[h, w, 3]`` and camera the candidates are compared at: ``search_long_side`` (> 0,
    downscaling only) or ``search_scale`` of the query's size."""
    camera = problem.camera
    if cfg.search_long_side > 0:
        scale = min(1.0, cfg.search_long_side / max(camera.width, camera.height))
    else:
        scale = cfg.search_scale
    return scale_image_and_camera(problem.query, camera, scale)
