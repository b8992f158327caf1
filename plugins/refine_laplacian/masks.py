"""Reliability masks of the refinement loss, computed from the render at the first iteration.

* :func:`laplacian_patch_mask` — the paper's mask: patch-wise mean |Laplacian| >= tau.
* :func:`authors_variance_mask` — the authors' released code: 10x10 blocks, variance of the
  3x3 Laplacian x 255^2 >= 0.02, dropped (full image) when at least half of the blocks pass.
"""

from __future__ import annotations

from typing import Any

import torch
import torch.nn.functional as F
from kornia.filters import laplacian

LUMA = (0.299, 0.587, 0.114)


def _grayscale(rgb: torch.Tensor) -> torch.Tensor:
    """``[1, 1, H, W]`` luma of an ``[H, W, 3]`` image."""
    weights = torch.tensor(LUMA, dtype=rgb.dtype, device=rgb.device)
    return (rgb * weights).sum(-1)[None, None]


def _patch_sums(values: torch.Tensor, patch_size: int) -> torch.Tensor:
    """Sums ``[Ph, Pw]`` over non-overlapping ``patch_size`` squares of ``values`` ``[H, W]`` (last ones partial)."""
    H, W = values.shape
    pad_h, pad_w = (-H) % patch_size, (-W) % patch_size
    padded = F.pad(values[None, None], (0, pad_w, 0, pad_h))
    return F.avg_pool2d(padded, patch_size, stride=patch_size, divisor_override=1)[0, 0]


def _patches_to_pixels(patches: torch.Tensor, patch_size: int, height: int, width: int) -> torch.Tensor:
    """Broadcast per-patch values ``[Ph, Pw]`` back to pixels ``[H, W]``."""
    return patches.repeat_interleave(patch_size, 0).repeat_interleave(patch_size, 1)[:height, :width]


def laplacian_patch_mask(
    rgb: torch.Tensor,
    valid: torch.Tensor,
    patch_size: int,
    tau: float,
    tau_mode: str = "quantile",
) -> tuple[torch.Tensor, dict[str, Any]]:
    """The paper's mask: keep the patches whose mean |Laplacian| is at least tau.

    Args:
        rgb: ``[H, W, 3]`` render at the initial pose.
        valid: ``[H, W]`` bool, pixels that may be used at all (e.g. alpha high enough). Scores
            average |Laplacian| over valid pixels whose 3x3 neighbourhood is valid, so the edge
            between the map and the empty background does not count as texture.
        patch_size: side of the square patches in pixels.
        tau: a score (``tau_mode="absolute"``) or a quantile in [0, 1] of the patch scores.

    Returns:
        (mask ``[H, W]`` bool, diagnostics with ``scores`` ``[Ph, Pw]``, the threshold and kept fraction).
    """
    if patch_size < 1:
        raise ValueError(f"patch_size must be >= 1, got {patch_size}")
    H, W = valid.shape
    with torch.no_grad():
        response = laplacian(_grayscale(rgb.detach()), kernel_size=3)[0, 0].abs()  # [H, W]
        inner = -F.max_pool2d(-valid.to(rgb.dtype)[None, None], 3, stride=1, padding=1)[0, 0]  # eroded valid
        counts = _patch_sums(inner, patch_size)
        scores = _patch_sums(response * inner, patch_size) / counts.clamp_min(1.0)  # [Ph, Pw]
        has_pixels = counts > 0
        if tau_mode == "quantile":
            if not 0.0 <= tau <= 1.0:
                raise ValueError(f"refiner.tau must be in [0, 1] with tau_mode=quantile, got {tau}")
            threshold = float(torch.quantile(scores[has_pixels], tau)) if has_pixels.any() else float("inf")
        elif tau_mode == "absolute":
            threshold = float(tau)
        else:
            raise ValueError(f"refiner.tau_mode must be 'quantile' or 'absolute', got {tau_mode!r}")
        keep_patch = has_pixels & (scores >= threshold)
        mask = _patches_to_pixels(keep_patch, patch_size, H, W) & valid
    return mask, {
        "threshold": threshold,
        "kept_patches": int(keep_patch.sum()),
        "total_patches": int(has_pixels.sum()),
        "scores": scores,
    }


def authors_variance_mask(
    rgb: torch.Tensor, valid: torch.Tensor, grid: int = 10, threshold: float = 0.02, drop_ratio: float = 0.5
) -> tuple[torch.Tensor, dict[str, Any]]:
    """The authors' mask: ``grid x grid`` blocks (the last row/column take the remainder), keep
    blocks with ``var(laplacian_3x3(block)) * 255^2 >= threshold``; the mask is dropped (all
    ``valid`` pixels used) when at least ``drop_ratio`` of the blocks pass, or when none does.

    Args:
        rgb: ``[H, W, 3]`` render at the initial pose; valid: ``[H, W]`` bool.
    """
    H, W = valid.shape
    block_h, block_w = max(1, H // grid), max(1, W // grid)
    rows = [(i * block_h, (i + 1) * block_h if i < grid - 1 else H) for i in range(grid)]
    cols = [(j * block_w, (j + 1) * block_w if j < grid - 1 else W) for j in range(grid)]
    mask = torch.zeros(H, W, dtype=torch.bool, device=valid.device)
    passed = 0
    with torch.no_grad():
        image = rgb.detach().permute(2, 0, 1)[None]  # [1, 3, H, W]
        for top, bottom in rows:
            for left, right in cols:
                if bottom - top < 2 or right - left < 2:  # reflect padding needs 2 pixels
                    continue
                variance = float(laplacian(image[..., top:bottom, left:right], kernel_size=3).var()) * 255.0**2
                if variance >= threshold:
                    mask[top:bottom, left:right] = True
                    passed += 1
    ratio = passed / float(grid * grid)
    dropped = ratio >= drop_ratio or passed == 0
    return (valid.clone() if dropped else mask & valid), {"passed_blocks": passed, "pass_ratio": ratio, "dropped": dropped}
