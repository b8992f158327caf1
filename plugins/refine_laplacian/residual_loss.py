"""How a pixel's photometric residual enters the refinement loss (the paper: plain L1, Eq. photo_loss).

A trained map has floaters, holes and wrong colours that no pose explains. Under an L1 each such pixel
pulls the pose with the same force as a well-explained one, and the minimum moves off the true pose.
``log_l1`` keeps the L1 for small residuals and lets the pull of a residual fall as ``c / (c + r)``
beyond the scale ``c``, a multiple of the median residual at the level's first render (fixed for the
level, so the losses of its iterations stay comparable).
"""

from __future__ import annotations

import math

import torch

RESIDUAL_LOSSES = ("l1", "log_l1")


def residual_scale(residual: torch.Tensor, weights: torch.Tensor, multiple: float) -> float:
    """``multiple`` x the median of ``residual`` ``[h, w]`` over the pixels with a non-zero weight ``[h, w]``."""
    kept = residual[weights > 0]
    if kept.numel() == 0:
        return float("inf")
    return max(float(multiple * kept.median()), 1e-6)


def residual_loss(residual: torch.Tensor, kind: str, scale: float) -> torch.Tensor:
    """Per-pixel loss ``[h, w]`` of the non-negative ``residual`` ``[h, w]``: ``r`` (``l1``) or
    ``c log(1 + r / c)`` (``log_l1``, ``c = scale``: slope 1 at 0, ``c / (c + r)`` beyond)."""
    if kind == "l1" or not math.isfinite(scale):  # per iteration: no tensor built for the check
        return residual
    if kind == "log_l1":
        return scale * torch.log1p(residual / scale)
    raise ValueError(f"refiner.residual_loss must be one of {', '.join(RESIDUAL_LOSSES)}, got {kind!r}")
