"""The paper's mask (Sec. III-D, Eqs. laplacian_score and binary_mask): split the render at the
initial pose into non-overlapping patches, score each by its mean |Laplacian|, keep the patches
scoring at least tau, for every later iteration of the level.

lsgsfw's reading: tau is a quantile of the scores by default (the paper gives no value), only
pixels rendered with alpha >= min_alpha count (the edge between map and background is no texture),
and query and render are compared after per-channel standardisation (``standardize``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
import torch.nn.functional as F

from .base import PixelMask, PixelWeights, alpha_valid, normalized, with_fraction_floor


@dataclass
class LaplacianMaskConfig:
    """Patch-wise mean |Laplacian| >= tau (``refiner/mask=laplacian``)."""

    name: str = "laplacian"
    patch_size: int = 8  # pixels (at the refinement resolution) per side of a patch
    tau_mode: str = "quantile"  # quantile: tau is a quantile of the patch scores; absolute: a score
    tau: float = 0.3
    # pixels whose initial render has lower alpha are ignored (0: keep all). 0.9, not 0.5: a pixel the map
    # covers only partly (a hole where Gaussians are missing, a thinned blurry region, the map's edge)
    # blends in the background and pulls the pose off; measured on the survey dev set (README)
    min_alpha: float = 0.9
    min_mask_fraction: float = 0.05  # a mask keeping fewer pixels than this falls back to the valid pixels
    # standardise query and render per channel (mean, std over the kept pixels) before the L1, so an
    # exposure / white-balance change between the query and the map does not bias the pose
    standardize: bool = True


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
    from kornia.filters import laplacian

    with torch.no_grad():
        response = laplacian(_grayscale(rgb.detach()), kernel_size=3)[0, 0].abs()  # [H, W]
        inner = -F.max_pool2d(-valid.to(rgb.dtype)[None, None], 3, stride=1, padding=1)[0, 0]  # eroded valid
        counts = _patch_sums(inner, patch_size)
        scores = _patch_sums(response * inner, patch_size) / counts.clamp_min(1.0)  # [Ph, Pw]
        has_pixels = counts > 0
        if tau_mode == "quantile":
            if not 0.0 <= tau <= 1.0:
                raise ValueError(f"refiner.mask.tau must be in [0, 1] with tau_mode=quantile, got {tau}")
            threshold = float(torch.quantile(scores[has_pixels], tau)) if has_pixels.any() else float("inf")
        elif tau_mode == "absolute":
            threshold = float(tau)
        else:
            raise ValueError(f"refiner.mask.tau_mode must be 'quantile' or 'absolute', got {tau_mode!r}")
        keep_patch = has_pixels & (scores >= threshold)
        mask = _patches_to_pixels(keep_patch, patch_size, H, W) & valid
    return mask, {
        "threshold": threshold,
        "kept_patches": int(keep_patch.sum()),
        "total_patches": int(has_pixels.sum()),
        "scores": scores,
    }


class LaplacianPatchMask(PixelMask):
    def __init__(self, cfg: LaplacianMaskConfig) -> None:
        if cfg.tau_mode not in ("quantile", "absolute"):
            raise ValueError(f"refiner.mask.tau_mode must be 'quantile' or 'absolute', got {cfg.tau_mode!r}")
        self.cfg = cfg
        self.standardize = cfg.standardize

    def select(self, rgb: torch.Tensor, alpha: torch.Tensor) -> tuple[PixelWeights, dict[str, Any]]:
        cfg, info = self.cfg, {}
        valid = alpha_valid(alpha, cfg.min_alpha, info)
        mask, details = laplacian_patch_mask(rgb, valid, cfg.patch_size, cfg.tau, cfg.tau_mode)
        info.update(threshold=details["threshold"], kept_patches=details["kept_patches"], total_patches=details["total_patches"])
        mask = with_fraction_floor(mask, valid, cfg.min_mask_fraction, info)
        return PixelWeights(normalized(mask, rgb.dtype)), info
