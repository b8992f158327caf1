"""How far a localized pose can be trusted: does the map, rendered there, look like the query?

The check is independent of the stages that produced the pose (it uses only the renderer), so
every pipeline variant gets the same confidence. It compares the structure of the two images, not
their colours: zero-mean normalised cross-correlation of gradient-magnitude images, after both are
blurred and downscaled so that sub-pixel misalignment and photometric changes (exposure, white
balance, haze, JPEG) do not matter, while a view of another place scores near zero.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from .interfaces import Renderer
from .types import Camera, GaussianScene

LUMA = (0.299, 0.587, 0.114)


def _structure(image: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """``[h, w]`` gradient magnitude of the grey, area-downscaled ``image`` ``[H, W, 3]``."""
    grey = (image.float() * torch.tensor(LUMA, device=image.device)).sum(-1)[None, None]  # [1, 1, H, W]
    small = F.interpolate(grey, size=size, mode="area")
    dx = small[..., :, 1:] - small[..., :, :-1]
    dy = small[..., 1:, :] - small[..., :-1, :]
    return (dx[..., :-1, :] ** 2 + dy[..., :, :-1] ** 2).sqrt()[0, 0]


def alignment_score(query: torch.Tensor, render_rgb: torch.Tensor, render_alpha: torch.Tensor, size: tuple[int, int] = (60, 80),
                    min_alpha: float = 0.5) -> float:
    """NCC in [-1, 1] of the structure of ``query`` and ``render_rgb`` (both ``[H, W, 3]``) over the
    pixels rendered with ``render_alpha`` ``[H, W]`` >= ``min_alpha``; 0 when too little is rendered."""
    a = _structure(query, size)
    b = _structure(render_rgb, size)
    alpha = F.interpolate(render_alpha.float()[None, None], size=size, mode="area")[0, 0, :-1, :-1]
    keep = alpha >= min_alpha
    if int(keep.sum()) < 0.25 * keep.numel():
        return 0.0
    a, b = a[keep], b[keep]
    a, b = a - a.mean(), b - b.mean()
    denominator = (a.norm() * b.norm()).clamp_min(1e-12)
    return float((a * b).sum() / denominator)


@torch.no_grad()
def pose_confidence(query: torch.Tensor, camera: Camera, cam_from_world: torch.Tensor, scene: GaussianScene, renderer: Renderer) -> float:
    """Confidence in [0, 1] of the pose ``[4, 4]`` for ``query`` ``[H, W, 3]``: the alignment score
    of a quarter-resolution render (negative correlations count as 0)."""
    height = max(8, camera.height // 4)
    width = max(8, camera.width // 4)
    small = camera.resized(width, height)
    render = renderer.render(scene, small, cam_from_world.to(scene.dtype if scene is not None else torch.float32))
    return max(0.0, alignment_score(query, render.rgb.clamp(0, 1), render.alpha, size=(max(8, height // 2), max(8, width // 2))))
