"""The paper's full-image baseline (``refiner/mask=none``): every pixel, compared as rendered.

Eq. photo_loss over the whole image domain Omega: no alpha test, no photometric standardisation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch

from .base import PixelMask, PixelWeights


@dataclass
class FullImageMaskConfig:
    """No mask (``refiner/mask=none``)."""

    name: str = "none"


class FullImageMask(PixelMask):
    standardize = False

    def __init__(self, cfg: FullImageMaskConfig) -> None:
        self.cfg = cfg

    def select(self, rgb: torch.Tensor, alpha: torch.Tensor) -> tuple[PixelWeights, dict[str, Any]]:
        height, width = alpha.shape
        return PixelWeights(torch.full((height, width), 1.0 / (height * width), dtype=rgb.dtype, device=rgb.device)), {"mask_fraction": 1.0}
