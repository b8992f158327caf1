"""Resize + centre crop to the network's input, and the exact pixel mapping back.

As the authors' image loader: Reloc3r-224 resizes the short side to 224 and crops the centre
224 x 224; Reloc3r-512 resizes the long side to 512 and crops the centre to multiples of 16
(a square image becomes 4:3). Pixel coordinates are continuous with pixel centres at +0.5, so a
resize is an exact scale per axis and a crop an exact shift:
``x_net = x_image * (W_resized / W) - crop_left`` (same for y).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F


@dataclass(frozen=True)
class InputTransform:
    """How one image became the network input."""

    image_size: tuple[int, int]  # (W, H) of the original image
    resized_size: tuple[int, int]  # (W, H) after the resize
    crop_offset: tuple[int, int]  # (left, top) of the crop in the resized image
    input_size: tuple[int, int]  # (W, H) of the network input

    @property
    def scale(self) -> tuple[float, float]:
        return (self.resized_size[0] / self.image_size[0], self.resized_size[1] / self.image_size[1])

    def to_input(self, pixels: torch.Tensor) -> torch.Tensor:
        """``[..., 2]`` image pixels -> network-input pixels."""
        scale = torch.tensor(self.scale, dtype=pixels.dtype)
        return pixels * scale - torch.tensor(self.crop_offset, dtype=pixels.dtype)

    def to_image(self, pixels: torch.Tensor) -> torch.Tensor:
        """``[..., 2]`` network-input pixels -> image pixels (inverse of :meth:`to_input`)."""
        scale = torch.tensor(self.scale, dtype=pixels.dtype)
        return (pixels + torch.tensor(self.crop_offset, dtype=pixels.dtype)) / scale


def plan_transform(width: int, height: int, variant: int, patch_size: int = 16) -> InputTransform:
    """The resize and crop of a ``width x height`` image for Reloc3r-``variant`` (224 or 512)."""
    if variant == 224:
        # short side -> 224 (long side rounded), then the centre 224 x 224
        scale = 224 / min(width, height)
        resized = (max(224, round(width * scale)), max(224, round(height * scale)))
        crop = (224, 224)
    elif variant == 512:
        scale = 512 / max(width, height)
        resized = (max(patch_size, round(width * scale)), max(patch_size, round(height * scale)))
        crop_w = (resized[0] // patch_size) * patch_size
        crop_h = (resized[1] // patch_size) * patch_size
        if resized[0] == resized[1]:  # the authors crop square images to 4:3
            crop_h = (3 * crop_w // 4 // patch_size) * patch_size
        crop = (crop_w, crop_h)
    else:
        raise ValueError(f"Reloc3r variant must be 224 or 512, got {variant}")
    # centre crop, left/top rounded down as the authors' integer centre
    offset = ((resized[0] - crop[0]) // 2, (resized[1] - crop[1]) // 2)
    return InputTransform((width, height), resized, offset, crop)


def prepare_input(image: torch.Tensor, transform: InputTransform) -> torch.Tensor:
    """``[H, W, 3]`` float in [0, 1] -> ``[1, 3, h, w]`` network input normalised to [-1, 1]
    (mean 0.5, std 0.5, which the authors' released inference code forgets)."""
    chw = torch.nan_to_num(image.detach().float(), nan=0.0).clamp(0.0, 1.0).permute(2, 0, 1)[None]  # [1, 3, H, W]
    if transform.resized_size != transform.image_size:
        w, h = transform.resized_size
        chw = F.interpolate(chw, size=(h, w), mode="bicubic", align_corners=False, antialias=True).clamp(0.0, 1.0)
    left, top = transform.crop_offset
    w, h = transform.input_size
    chw = chw[..., top : top + h, left : left + w]
    return (chw - 0.5) / 0.5
