"""Alpha validity (``refiner/mask=alpha_valid``): every pixel the map covers, no texture test.

Pixels whose render at the level's start has alpha below ``min_alpha`` (background where the map
ends) are left out; query and render are standardised per channel over the rest by default. This is
what ``refiner.mask=none`` did before it became the paper's full-image baseline.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch

from .base import PixelMask, PixelWeights, alpha_valid, normalized, with_fraction_floor


@dataclass
class AlphaValidMaskConfig:
    """The pixels rendered with enough alpha (``refiner/mask=alpha_valid``)."""

    name: str = "alpha_valid"
    min_alpha: float = 0.9  # pixels whose initial render has lower alpha are ignored (as refiner/mask=laplacian)
    standardize: bool = True  # per-channel standardisation over the kept pixels before the L1


class AlphaValidMask(PixelMask):
    def __init__(self, cfg: AlphaValidMaskConfig) -> None:
        self.cfg = cfg
        self.standardize = cfg.standardize

    def select(self, rgb: torch.Tensor, alpha: torch.Tensor) -> tuple[PixelWeights, dict[str, Any]]:
        info: dict[str, Any] = {}
        valid = alpha_valid(alpha, self.cfg.min_alpha, info)
        valid = with_fraction_floor(valid, valid, 0.0, info)
        return PixelWeights(normalized(valid, rgb.dtype)), info
