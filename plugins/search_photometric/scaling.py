"""Downscale an image together with its camera (K scaled with it)."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from lsgsfw.types import Camera


def scale_image_and_camera(image: torch.Tensor, camera: Camera, scale: float) -> tuple[torch.Tensor, Camera]:
    """``image`` ``[H, W, 3]`` and ``camera`` resized by ``scale`` (antialiased bilinear).

    Bilinear with ``align_corners=False`` maps pixel centres as ``Camera.resized`` scales K, so
    the pair stays consistent (pixel centres at +0.5).
    """
    if not 0.0 < scale <= 1.0:
        raise ValueError(f"scale must be in (0, 1], got {scale}")
    if tuple(image.shape[:2]) != (camera.height, camera.width):
        raise ValueError(f"image is {tuple(image.shape[:2])} (H, W) but its camera is {camera.height}x{camera.width}")
    small = camera.scaled(scale)
    if (small.width, small.height) == (camera.width, camera.height):
        return image, camera
    resized = F.interpolate(
        image.permute(2, 0, 1)[None], size=(small.height, small.width), mode="bilinear", align_corners=False, antialias=True
    )[0].permute(1, 2, 0)
    return resized.clamp(0.0, 1.0).contiguous(), small
