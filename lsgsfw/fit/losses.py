"""Photometric loss and image metrics of the fit: L1 + weight x D-SSIM (kornia's SSIM), PSNR."""

from __future__ import annotations

import math

import torch

SSIM_WINDOW = 11  # the Inria trainer's Gaussian window


def _bchw(image: torch.Tensor) -> torch.Tensor:
    """``[H, W, 3]`` -> ``[1, 3, H, W]`` (kornia's layout)."""
    return image.permute(2, 0, 1)[None]


def ssim(rendered: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean SSIM of two ``[H, W, 3]`` images in [0, 1] (scalar tensor, differentiable)."""
    import kornia

    return kornia.metrics.ssim(_bchw(rendered), _bchw(target), SSIM_WINDOW, max_val=1.0).mean()


def photometric_loss(rendered: torch.Tensor, target: torch.Tensor, ssim_weight: float) -> torch.Tensor:
    """``(1 - w) |rendered - target|_1 + w (1 - SSIM)`` of ``[H, W, 3]`` images (scalar tensor)."""
    l1 = (rendered - target).abs().mean()
    if ssim_weight <= 0:
        return l1
    return (1.0 - ssim_weight) * l1 + ssim_weight * (1.0 - ssim(rendered, target))


def psnr(rendered: torch.Tensor, target: torch.Tensor) -> float:
    """PSNR in dB of images in [0, 1] (inf when they are equal)."""
    mse = float(((rendered.detach().clamp(0, 1) - target) ** 2).mean())
    return math.inf if mse == 0 else -10.0 * math.log10(mse)


__all__ = ["photometric_loss", "psnr", "ssim"]
