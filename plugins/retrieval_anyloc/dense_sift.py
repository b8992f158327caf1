"""Dense RootSIFT on a grid at several scales (the local features of DenseVLAD); no weights.

A direct torch implementation (cheaper than a keypoint-list SIFT: one orientation histogram per
scale, one separable filter for the spatial binning, strided slicing for the 4 x 4 cells):

1. smooth the grey image with sigma = bin size / 6 (as vl_phow), central-difference gradients;
2. soft-assign each pixel's gradient magnitude to two of 8 orientation bins -> ``[8, H, W]``;
3. bilinear spatial binning = a triangular filter of half-width ``bin_size`` (two box filters);
4. every ``stride`` pixels read the 4 x 4 cell centres -> 128-D;
5. SIFT normalisation (L2, clip at 0.2, L2) then RootSIFT (L1, sqrt).
"""

from __future__ import annotations

import math
from typing import Any

import torch
import torch.nn.functional as F

from .backbone import DenseBackbone, resize_long_side

NUM_ORIENTATIONS = 8
NUM_CELLS = 4  # 4 x 4 spatial cells -> 8 * 16 = 128-D
SIFT_CLIP = 0.2
_LUMA = torch.tensor([0.299, 0.587, 0.114])


def _gaussian_kernel(sigma: float) -> torch.Tensor:
    radius = max(1, int(math.ceil(3 * sigma)))
    offsets = torch.arange(-radius, radius + 1, dtype=torch.float32)
    kernel = torch.exp(-0.5 * (offsets / sigma) ** 2)
    return kernel / kernel.sum()  # [2r + 1]


def _separable_filter(maps: torch.Tensor, kernel: torch.Tensor, padding_mode: str) -> torch.Tensor:
    """Filter every channel of ``maps`` ``[1, C, H, W]`` with ``kernel`` ``[K]`` along x and y."""
    channels, radius = maps.shape[1], kernel.numel() // 2
    kx = kernel.view(1, 1, 1, -1).expand(channels, 1, 1, -1)
    ky = kernel.view(1, 1, -1, 1).expand(channels, 1, -1, 1)
    maps = F.conv2d(F.pad(maps, (radius, radius, 0, 0), mode=padding_mode), kx, groups=channels)
    return F.conv2d(F.pad(maps, (0, 0, radius, radius), mode=padding_mode), ky, groups=channels)


def orientation_histograms(gray: torch.Tensor) -> torch.Tensor:
    """Gradient magnitude split over 8 orientation bins ``[1, 8, H, W]`` of ``gray`` ``[1, 1, H, W]``."""
    padded = F.pad(gray, (1, 1, 1, 1), mode="replicate")
    gx = 0.5 * (padded[..., 1:-1, 2:] - padded[..., 1:-1, :-2])  # [1, 1, H, W]
    gy = 0.5 * (padded[..., 2:, 1:-1] - padded[..., :-2, 1:-1])
    magnitude = torch.sqrt(gx * gx + gy * gy)
    position = torch.atan2(gy, gx).remainder(2 * math.pi) * (NUM_ORIENTATIONS / (2 * math.pi))  # in [0, 8)
    lower = position.floor()
    upper_weight = position - lower
    lower_bin = lower.long() % NUM_ORIENTATIONS
    histograms = torch.zeros(1, NUM_ORIENTATIONS, *gray.shape[-2:], dtype=gray.dtype)
    histograms.scatter_add_(1, lower_bin, magnitude * (1 - upper_weight))
    histograms.scatter_add_(1, (lower_bin + 1) % NUM_ORIENTATIONS, magnitude * upper_weight)
    return histograms


def _box_sums(maps: torch.Tensor, width: int, dim: int) -> torch.Tensor:
    """Sums of ``width`` consecutive entries along ``dim`` (output shorter by ``width - 1``)."""
    cumulative = torch.cumsum(maps, dim=dim)
    zero = torch.zeros_like(cumulative.narrow(dim, 0, 1))
    cumulative = torch.cat([zero, cumulative], dim=dim)
    length = cumulative.shape[dim] - width
    return cumulative.narrow(dim, width, length) - cumulative.narrow(dim, 0, length)


def triangle_filter(maps: torch.Tensor, bin_size: int) -> torch.Tensor:
    """Weight ``(1 - |dx|/b)(1 - |dy|/b)`` sums of ``maps`` ``[1, C, H, W]`` around every pixel (zero outside).

    This is SIFT's bilinear spatial binning. The triangle is two box filters of width b in a row,
    each computed from cumulative sums (cheaper than a depthwise convolution).
    """
    if bin_size == 1:
        return maps
    out = F.pad(maps, (bin_size - 1,) * 4)
    for dim in (-1, -2):
        out = _box_sums(_box_sums(out, bin_size, dim), bin_size, dim)
    return out / float(bin_size * bin_size)


def dense_rootsift(gray: torch.Tensor, bin_size: int, stride: int) -> tuple[torch.Tensor, torch.Tensor]:
    """RootSIFT descriptors ``[N, 128]`` on a grid and each window's mean gradient magnitude ``[N]``.

    Args:
        gray: ``[1, 1, H, W]`` grey image in [0, 1].
        bin_size: cell size in pixels (a descriptor covers ``4 * bin_size`` pixels square).
        stride: grid step in pixels.
    """
    sigma = bin_size / 6.0
    if sigma > 0.3:
        gray = _separable_filter(gray, _gaussian_kernel(sigma), "replicate")
    histograms = orientation_histograms(gray)  # [1, 8, H, W]
    cells = triangle_filter(histograms, bin_size)[0]  # [8, H, W]: cell sums at each centre
    height, width = gray.shape[-2:]
    span = (NUM_CELLS - 1) * bin_size  # distance of the first to the last cell centre
    first = bin_size // 2  # the window [first - b/2, first + span + b/2) starts at the border
    if height <= first + span or width <= first + span:
        return torch.zeros(0, NUM_ORIENTATIONS * NUM_CELLS**2), torch.zeros(0)
    num_rows = (height - span - (bin_size - bin_size // 2) - first) // stride + 1
    num_cols = (width - span - (bin_size - bin_size // 2) - first) // stride + 1
    if num_rows <= 0 or num_cols <= 0:
        return torch.zeros(0, NUM_ORIENTATIONS * NUM_CELLS**2), torch.zeros(0)
    parts = []
    for i in range(NUM_CELLS):
        row0 = first + i * bin_size
        for j in range(NUM_CELLS):
            col0 = first + j * bin_size
            parts.append(cells[:, row0 : row0 + stride * (num_rows - 1) + 1 : stride, col0 : col0 + stride * (num_cols - 1) + 1 : stride])
    raw = torch.stack(parts, dim=0)  # [16 cells, 8 orientations, gh, gw]
    raw = raw.flatten(0, 1).flatten(1).T  # [N, 128]
    contrast = raw.sum(dim=1) / (NUM_CELLS * bin_size) ** 2  # mean gradient magnitude per pixel
    descriptors = F.normalize(raw, dim=1).clamp(max=SIFT_CLIP)
    descriptors = F.normalize(descriptors, dim=1)
    descriptors = torch.sqrt(F.normalize(descriptors, p=1, dim=1))  # RootSIFT: unit L2 norm
    return descriptors, contrast


class DenseSiftBackbone(DenseBackbone):
    """RootSIFT descriptors every ``stride`` pixels for each spatial bin size in ``bin_sizes``.

    Windows whose mean gradient magnitude is below ``min_contrast`` (flat sky, empty render
    background) are dropped, as vl_phow does; if every window is flat all are kept, so an image
    always has descriptors.
    """

    dim = NUM_ORIENTATIONS * NUM_CELLS**2

    def __init__(self, image_size: int = 320, bin_sizes: list[int] | None = None, stride: int = 4, min_contrast: float = 0.005) -> None:
        self.image_size = int(image_size)
        self.bin_sizes = [int(b) for b in (bin_sizes or [4, 6])]
        if not self.bin_sizes or min(self.bin_sizes) < 1 or stride < 1:
            raise ValueError(f"retriever.backbone.bin_sizes must be positive and retriever.backbone.stride >= 1, got {self.bin_sizes}, {stride}")
        self.stride = int(stride)
        self.min_contrast = float(min_contrast)

    def settings(self) -> dict[str, Any]:
        return {
            "backbone": "dense_sift", "image_size": self.image_size, "bin_sizes": self.bin_sizes,
            "stride": self.stride, "min_contrast": self.min_contrast, "version": 1,
        }

    @torch.no_grad()
    def describe(self, image: torch.Tensor) -> torch.Tensor:
        rgb = resize_long_side(image, self.image_size).clamp(0, 1)  # [1, 3, h, w]
        gray = (rgb * _LUMA.view(1, 3, 1, 1)).sum(dim=1, keepdim=True)  # [1, 1, h, w]
        per_scale = [dense_rootsift(gray, b, self.stride) for b in self.bin_sizes]
        descriptors = torch.cat([d for d, _ in per_scale])  # [N, 128]
        contrast = torch.cat([c for _, c in per_scale])  # [N]
        keep = contrast >= self.min_contrast
        if bool(keep.any()):
            descriptors = descriptors[keep]
        return descriptors
