"""Selection rules over a 1D curve of candidate losses: the paper's and the authors' code."""

from __future__ import annotations

import torch


def discrete_gradient(losses: torch.Tensor) -> torch.Tensor:
    """``(|L_k - L_{k-1}| + |L_{k+1} - L_k|) / 2`` ``[S]``, one-sided at the two ends.

    Args:
        losses: ``[S]`` with S >= 1 (a single candidate has gradient 0).
    """
    if losses.numel() < 2:
        return torch.zeros_like(losses)
    diffs = (losses[1:] - losses[:-1]).abs()  # [S-1]
    grad = torch.empty_like(losses)
    grad[0] = diffs[0]
    grad[-1] = diffs[-1]
    grad[1:-1] = 0.5 * (diffs[:-1] + diffs[1:])
    return grad


def _min_max(values: torch.Tensor) -> torch.Tensor:
    span = values.max() - values.min()
    if not torch.isfinite(span) or span <= 0:
        return torch.zeros_like(values)
    return (values - values.min()) / span


def paper_scores(losses: torch.Tensor, alpha: float, beta: float, eps: float, normalize: bool) -> torch.Tensor:
    """``alpha * L_k + beta / (grad L_k + eps)`` ``[S]``; lower is better.

    With ``normalize`` each of the two terms is min-max normalised over k first, so that
    alpha and beta weigh quantities of the same range whatever the loss scale.
    """
    loss_term = losses
    gradient_term = 1.0 / (discrete_gradient(losses) + eps)
    if normalize:
        loss_term = _min_max(loss_term)
        gradient_term = _min_max(gradient_term)
    return alpha * loss_term + beta * gradient_term


def window_vote(losses: torch.Tensor, window: int) -> tuple[int, str]:
    """The authors' rule: windows of ``window`` losses vote for their interior minima.

    Every window position whose minimum is not at one of its two ends adds the window's mean
    |Δloss| to that minimum's score; the best score wins. Without any interior minimum (or with
    fewer candidates than the window) the global minimum is taken.

    Returns:
        (selected index, how it was selected).
    """
    count = losses.numel()
    if count == 0:
        raise ValueError("window_vote needs at least one loss")
    w = int(window)
    strength = torch.zeros(count, dtype=losses.dtype)
    if 3 <= w <= count:
        step_sizes = (losses[1:] - losses[:-1]).abs()  # [S-1]
        for start in range(count - w + 1):
            local = int(torch.argmin(losses[start:start + w]))
            if 0 < local < w - 1:
                strength[start + local] += step_sizes[start:start + w - 1].mean()
    if strength.max() > 0:
        return int(torch.argmax(strength)), "window_vote"
    return int(torch.argmin(losses)), "global_minimum"
