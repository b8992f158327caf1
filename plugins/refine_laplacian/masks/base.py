"""What a refinement mask is: the pixels of the L1 (the paper's Omega, Eq. photo_loss) and how they
are compared, chosen from the render at the start of a pyramid level.

A mask is a :class:`PixelMask`; :meth:`PixelMask.select` returns :class:`PixelWeights` (``[h, w]``,
summing to 1) that the loss uses at every iteration of the level. Most masks are fixed for the
level (the paper: "only masked images are applied ... for all subsequent iterations"); a mask may
re-select from each iteration's render instead (:class:`PixelWeights` subclasses override ``at``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import torch


class PixelWeights:
    """Loss weights ``[h, w]`` summing to 1, fixed for the level."""

    def __init__(self, weights: torch.Tensor) -> None:
        self.weights = weights

    def at(self, rgb: torch.Tensor) -> torch.Tensor:
        """The weights ``[h, w]`` for the loss of one iteration's render ``rgb`` ``[h, w, 3]``."""
        return self.weights

    @property
    def fixed(self) -> bool:
        """The same weights at every iteration, so the refiner may gather them once: true unless a
        subclass overrides :meth:`at` (a mask that re-selects from each render)."""
        return type(self).at is PixelWeights.at


class PixelMask(ABC):
    """Chooses which pixels of a level enter the L1 and with what weight."""

    #: compare per-channel standardised images (mean and std over the level's weights)
    standardize: bool = False

    @abstractmethod
    def select(self, rgb: torch.Tensor, alpha: torch.Tensor) -> tuple[PixelWeights, dict[str, Any]]:
        """Weights from the render at the level's start, ``rgb`` ``[h, w, 3]`` and ``alpha`` ``[h, w]``,
        and diagnostics (at least ``mask_fraction``, the share of pixels with a non-zero weight)."""


def normalized(mask: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
    """A boolean mask ``[h, w]`` as weights summing to 1."""
    weights = mask.to(dtype)
    return weights / weights.sum()


def alpha_valid(alpha: torch.Tensor, min_alpha: float, info: dict[str, Any]) -> torch.Tensor:
    """Pixels ``[h, w]`` with ``alpha >= min_alpha`` (all with ``min_alpha <= 0``); every pixel when
    none qualifies (nothing rendered: better all than none). Records ``valid_fraction`` in ``info``."""
    valid = alpha >= min_alpha if min_alpha > 0 else torch.ones_like(alpha, dtype=torch.bool)
    info["valid_fraction"] = float(valid.float().mean())
    if not valid.any():
        info["fallback"] = "no pixel with enough alpha"
        return torch.ones_like(valid)
    return valid


def with_fraction_floor(mask: torch.Tensor, fallback: torch.Tensor, min_fraction: float, info: dict[str, Any]) -> torch.Tensor:
    """``mask`` ``[h, w]``, or ``fallback`` when it keeps fewer than ``min_fraction`` of the pixels;
    records ``mask_fraction`` of the result in ``info``."""
    kept = float(mask.float().mean())
    if kept < min_fraction:
        info["fallback"] = f"mask kept {kept:.3f} < min_mask_fraction; using the valid pixels"
        mask = fallback
    info["mask_fraction"] = float(mask.float().mean())
    return mask
