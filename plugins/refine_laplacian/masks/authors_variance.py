"""The authors' released mask (``src/utils/loss.py`` of xzhang-z/LSGS-Loc, ``compute_loss``).

A fixed ``grid x grid`` block grid (the last row / column take the remainder); a block passes when
the variance of the 3x3 Laplacian of its render, x 255^2, reaches ``threshold``. The loss is the
mean of the passing blocks' L1, each block weighing the same whatever its size; with no passing
block it is the full-image L1. If at least ``drop_ratio`` of the blocks pass at the first iteration,
the mask is dropped for the rest of the run (full-image L1 from the second iteration on); otherwise
the blocks are selected again from every iteration's render. No alpha test and no photometric
standardisation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch

from .base import PixelMask, PixelWeights

Block = tuple[int, int, int, int]  # top, bottom, left, right


@dataclass
class AuthorsVarianceMaskConfig:
    """The released code's block-variance mask (``refiner/mask=authors_variance``)."""

    name: str = "authors_variance"
    grid: int = 10  # blocks per side
    threshold: float = 0.02  # var(3x3 Laplacian) * 255^2 of a passing block
    drop_ratio: float = 0.5  # this share of passing blocks at the first iteration drops the mask


def block_grid(height: int, width: int, grid: int) -> list[Block]:
    """The ``grid x grid`` blocks of an image; the last row and column take the remainder."""
    block_h, block_w = max(1, height // grid), max(1, width // grid)
    rows = [(i * block_h, (i + 1) * block_h if i < grid - 1 else height) for i in range(grid)]
    cols = [(j * block_w, (j + 1) * block_w if j < grid - 1 else width) for j in range(grid)]
    return [(top, bottom, left, right) for top, bottom in rows for left, right in cols]


def passing_blocks(rgb: torch.Tensor, blocks: list[Block], threshold: float) -> list[Block]:
    """The blocks of ``rgb`` ``[H, W, 3]`` whose Laplacian variance x 255^2 reaches ``threshold``."""
    from kornia.filters import laplacian

    image = rgb.detach().permute(2, 0, 1)[None]  # [1, 3, H, W]
    kept = []
    with torch.no_grad():
        for top, bottom, left, right in blocks:
            if bottom - top < 2 or right - left < 2:  # reflect padding needs 2 pixels
                continue
            if float(laplacian(image[..., top:bottom, left:right], kernel_size=3).var()) * 255.0**2 >= threshold:
                kept.append((top, bottom, left, right))
    return kept


def block_weights(blocks: list[Block], height: int, width: int, like: torch.Tensor) -> torch.Tensor:
    """Weights ``[H, W]`` (dtype and device of ``like``) that average the blocks' mean L1 with equal
    weight; uniform without blocks."""
    if not blocks:
        return torch.full((height, width), 1.0 / (height * width), dtype=like.dtype, device=like.device)
    weights = torch.zeros(height, width, dtype=like.dtype, device=like.device)
    for top, bottom, left, right in blocks:
        weights[top:bottom, left:right] = 1.0 / (len(blocks) * (bottom - top) * (right - left))
    return weights


def authors_variance_mask(
    rgb: torch.Tensor, valid: torch.Tensor, grid: int = 10, threshold: float = 0.02, drop_ratio: float = 0.5
) -> tuple[torch.Tensor, dict[str, Any]]:
    """The first iteration's decision as a pixel mask ``[H, W]``: the passing blocks, or every
    ``valid`` pixel when the mask is dropped (at least ``drop_ratio`` pass) or when none passes.

    Args:
        rgb: ``[H, W, 3]`` render at the initial pose; valid: ``[H, W]`` bool.
    """
    H, W = valid.shape
    passed = passing_blocks(rgb, block_grid(H, W, grid), threshold)
    mask = torch.zeros(H, W, dtype=torch.bool, device=valid.device)
    for top, bottom, left, right in passed:
        mask[top:bottom, left:right] = True
    ratio = len(passed) / float(grid * grid)
    dropped = ratio >= drop_ratio or not passed
    return (valid.clone() if dropped else mask & valid), {"passed_blocks": len(passed), "pass_ratio": ratio, "dropped": dropped}


class ReselectedBlocks(PixelWeights):
    """Block weights selected again from each iteration's render; after a drop, the full image
    from the second iteration on (the first keeps the blocks it was scored with)."""

    def __init__(self, first_blocks: list[Block], dropped: bool, grid: int, threshold: float, shape: tuple[int, int], like: torch.Tensor) -> None:
        self.height, self.width = shape
        super().__init__(block_weights(first_blocks, self.height, self.width, like))
        self.dropped, self.grid, self.threshold = dropped, grid, threshold
        self.blocks = block_grid(self.height, self.width, grid)
        self.calls = 0

    def at(self, rgb: torch.Tensor) -> torch.Tensor:
        self.calls += 1
        if self.calls == 1:
            return self.weights  # the first iteration renders the level's start pose again
        if self.dropped:
            return torch.full_like(self.weights, 1.0 / (self.height * self.width))
        return block_weights(passing_blocks(rgb, self.blocks, self.threshold), self.height, self.width, self.weights)


class AuthorsVarianceMask(PixelMask):
    standardize = False

    def __init__(self, cfg: AuthorsVarianceMaskConfig) -> None:
        if cfg.grid < 1 or not 0.0 < cfg.drop_ratio <= 1.0:
            raise ValueError(f"refiner.mask.grid must be >= 1 and refiner.mask.drop_ratio in (0, 1], got {cfg.grid}, {cfg.drop_ratio}")
        self.cfg = cfg

    def select(self, rgb: torch.Tensor, alpha: torch.Tensor) -> tuple[PixelWeights, dict[str, Any]]:
        cfg = self.cfg
        height, width = alpha.shape
        passed = passing_blocks(rgb, block_grid(height, width, cfg.grid), cfg.threshold)
        ratio = len(passed) / float(cfg.grid * cfg.grid)
        dropped = ratio >= cfg.drop_ratio
        weights = ReselectedBlocks(passed, dropped, cfg.grid, cfg.threshold, (height, width), rgb)
        info = {"passed_blocks": len(passed), "pass_ratio": ratio, "dropped": dropped,
                "mask_fraction": float((weights.weights > 0).float().mean())}
        return weights, info
