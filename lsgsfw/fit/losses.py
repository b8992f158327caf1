"""Photometric loss and image metrics of the fit: L1 + weight x D-SSIM (kornia's SSIM), PSNR."""

from __future__ import annotations

import math

import torch

SSIM_WINDOW, SSIM_SIGMA = 11, 1.5  # the Gaussian window of the Inria trainer and of kornia's default
SSIM_C1, SSIM_C2, SSIM_EPS = 0.01**2, 0.03**2, 1e-12  # kornia's constants for max_val 1


def _bchw(image: torch.Tensor) -> torch.Tensor:
    """``[H, W, 3]`` -> ``[1, 3, H, W]`` (kornia's layout)."""
    return image.permute(2, 0, 1)[None]


def ssim(rendered: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean SSIM of two ``[H, W, 3]`` images in [0, 1] (scalar tensor, differentiable).

    The value of ``kornia.metrics.ssim`` (11 px Gaussian window, sigma 1.5, reflect border: the
    test checks they agree), with kornia's filter run once over the five stacked local moments
    instead of once per moment: 40 % less time forward + backward at 320x240 on one core.
    """
    from kornia.filters import filter2d_separable, get_gaussian_kernel1d

    x, y = _bchw(rendered), _bchw(target)
    kernel = get_gaussian_kernel1d(SSIM_WINDOW, SSIM_SIGMA, device=x.device, dtype=x.dtype)
    moments = filter2d_separable(torch.cat([x, y, x * x, y * y, x * y], 1), kernel, kernel)  # [1, 15, H, W]
    mu_x, mu_y, xx, yy, xy = moments.split(3, 1)
    var_x, var_y, cov = xx - mu_x * mu_x, yy - mu_y * mu_y, xy - mu_x * mu_y
    numerator = (2 * mu_x * mu_y + SSIM_C1) * (2 * cov + SSIM_C2)
    denominator = (mu_x * mu_x + mu_y * mu_y + SSIM_C1) * (var_x + var_y + SSIM_C2)
    return (numerator / (denominator + SSIM_EPS)).mean()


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
