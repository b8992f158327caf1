"""Downscale an image together with its camera (K scaled with it)."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from .types import Camera


def scale_image_and_camera(image: torch.Tensor, camera: Camera, scale: float) -> tuple[torch.Tensor, Camera]:
    """``image`` ``[H, W, 3]`` and ``camera`` resized by ``scale`` (area averaging).

    Area averaging maps pixel footprints as ``Camera.resized`` scales K (pixel centres at +0.5).
    It is also the filter closest to what a renderer produces at the low resolution: a wider
    antialiasing kernel blurs the query more than the render and biases the pose (measured on
    the mock plane: 3.5x the residual at the true pose, and a minimum off the true pose).
    """
    if not 0.0 < scale <= 1.0:
        raise ValueError(f"scale must be in (0, 1], got {scale}")
    if tuple(image.shape[:2]) != (camera.height, camera.width):
        raise ValueError(f"image is {tuple(image.shape[:2])} (H, W) but its camera is {camera.height}x{camera.width}")
    small = camera.scaled(scale)
    if (small.width, small.height) == (camera.width, camera.height):
        return image, camera
    resized = F.interpolate(image.permute(2, 0, 1)[None], size=(small.height, small.width), mode="area")[0].permute(1, 2, 0)
    return resized.clamp(0.0, 1.0).contiguous(), small
