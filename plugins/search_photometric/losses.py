"""Photometric losses of candidate renders against the query."""

from __future__ import annotations

import torch


def l1_per_candidate(rgb: torch.Tensor, query: torch.Tensor, alpha: torch.Tensor | None = None, min_alpha: float = 0.0) -> torch.Tensor:
    """Mean absolute colour difference per candidate ``[B]``.

    Args:
        rgb: ``[B, H, W, 3]`` renders.
        query: ``[H, W, 3]``.
        alpha: ``[B, H, W]`` rendered opacity; with ``min_alpha > 0`` pixels below it are left out
            (a candidate with no pixel left keeps its full-image loss).
    """
    diff = (rgb - query[None]).abs().mean(-1)  # [B, H, W]
    full = diff.flatten(1).mean(1)
    if alpha is None or min_alpha <= 0.0:
        return full
    keep = (alpha >= min_alpha).to(diff.dtype)  # [B, H, W]
    kept = keep.flatten(1).sum(1)
    masked = (diff * keep).flatten(1).sum(1) / kept.clamp_min(1.0)
    return torch.where(kept > 0, masked, full)
