"""The query's central patch located in the reference from decoder cross-attention.

Heads are averaged; the ``num_center_tokens`` query tokens nearest the input centre each pick
their ``top_k`` reference tokens after border tokens are down-weighted (weight 0 drops them,
as the authors do: border patches attract attention without matching anything); the match is
the attention-weighted mean of those token centres, averaged over the central tokens. Token
``(row i, column j)`` covers input pixels ``[16 j, 16 j + 16) x [16 i, 16 i + 16)``, so its centre
is ``((j + 0.5) * 16, (i + 0.5) * 16)`` in network-input pixels (centres at +0.5).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass
class AttentionMatch:
    """Network-input pixels ``[2]`` of the central query patch and of its match in the reference."""

    query_pixel: torch.Tensor
    ref_pixel: torch.Tensor
    center_tokens: torch.Tensor  # [C] query token indices
    top_tokens: torch.Tensor  # [C, k] reference token indices
    top_mass: float  # mean attention mass of the chosen reference tokens (uniform: k / N)


def token_centers(grid: tuple[int, int], patch_size: int) -> torch.Tensor:
    """``[h*w, 2]`` (x, y) input-pixel centres of the tokens of a ``(rows, cols)`` grid, row-major."""
    rows, cols = torch.meshgrid(torch.arange(grid[0], dtype=torch.float64), torch.arange(grid[1], dtype=torch.float64), indexing="ij")
    return torch.stack([(cols.reshape(-1) + 0.5) * patch_size, (rows.reshape(-1) + 0.5) * patch_size], dim=-1)


def border_weights(grid: tuple[int, int], border_width: int, border_weight: float) -> torch.Tensor:
    """``[h*w]`` 1 inside, ``border_weight`` for tokens within ``border_width`` of the grid's edge."""
    rows, cols = torch.meshgrid(torch.arange(grid[0]), torch.arange(grid[1]), indexing="ij")
    on_border = (rows < border_width) | (rows >= grid[0] - border_width) | (cols < border_width) | (cols >= grid[1] - border_width)
    weights = torch.ones(grid, dtype=torch.float64)
    weights[on_border] = border_weight
    return weights.reshape(-1)


def central_tokens(grid: tuple[int, int], patch_size: int, count: int) -> torch.Tensor:
    """``[count]`` indices of the tokens whose centres are nearest the input's centre (ties: index order)."""
    centers = token_centers(grid, patch_size)
    middle = torch.tensor([grid[1] * patch_size / 2.0, grid[0] * patch_size / 2.0], dtype=torch.float64)
    distance = (centers - middle).norm(dim=-1)
    return torch.sort(distance, stable=True).indices[: min(count, distance.numel())]


def match_center(
    attention: torch.Tensor,
    query_grid: tuple[int, int],
    ref_grid: tuple[int, int],
    patch_size: int,
    num_center_tokens: int = 4,
    top_k: int = 5,
    border_weight: float = 0.0,
    border_width: int = 1,
) -> AttentionMatch:
    """Match of the query's central patch from ``attention`` ``[heads, Nq, Nk]`` (or ``[Nq, Nk]``)
    of query tokens to reference tokens."""
    if attention.ndim == 3:
        attention = attention.mean(dim=0)  # average the heads -> [Nq, Nk]
    n_query, n_ref = attention.shape
    if n_query != query_grid[0] * query_grid[1] or n_ref != ref_grid[0] * ref_grid[1]:
        raise ValueError(f"attention {tuple(attention.shape)} does not fit grids {query_grid} x {ref_grid}")
    attention = attention.double()
    center = central_tokens(query_grid, patch_size, num_center_tokens)  # [C]
    weighted = attention[center] * border_weights(ref_grid, border_width, border_weight)  # [C, Nk]
    if not (weighted > 0).any():  # every token is on the border (tiny grids): fall back to raw attention
        weighted = attention[center]
    k = min(top_k, n_ref)
    values, top = weighted.topk(k, dim=-1)  # [C, k]
    ref_centers = token_centers(ref_grid, patch_size)[top]  # [C, k, 2]
    mass = values.sum(dim=-1, keepdim=True)  # [C, 1]
    per_token = torch.where(mass > 0, (values[..., None] * ref_centers).sum(dim=1) / mass.clamp_min(1e-300), ref_centers.mean(dim=1))
    query_pixel = token_centers(query_grid, patch_size)[center].mean(dim=0)
    top_mass = float(attention[center].gather(1, top).sum(dim=-1).mean())
    return AttentionMatch(query_pixel, per_token.mean(dim=0), center, top, top_mass)
