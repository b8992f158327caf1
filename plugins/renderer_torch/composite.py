"""Front-to-back compositing of tile rows as a ``torch.autograd.Function`` with a hand-written backward.

Layout (see :mod:`rasterize`): row ``r`` is one (tile, Gaussian) pair, column ``p`` one pixel of
that tile; the rows of a tile are consecutive and in depth order. For a pixel, with ``alpha_i``
the rows' opacities there, ``T_i = prod_{j<i} (1 - alpha_j)`` and ``w_i = alpha_i T_i`` (rows
after the early stop get ``w = 0``), the outputs are ``sum_i w_i f_i`` (colour, depth) and
``sum_i w_i`` (alpha). The backward pass uses

    dL/dalpha_i = T_i (f_i . gC + gA) - (sum_{k > i} w_k (f_k . gC + gA)) / (1 - alpha_i)

with the suffix sum as a segmented reverse scan, then the chain rule through
``alpha = min(0.99, o exp(-sigma))``, ``sigma = d^T conic d / 2`` to the row parameters.
"""

from __future__ import annotations

import math

import torch

from .projection import ALPHA_MIN

ALPHA_MAX = 0.99
TRANSMITTANCE_MIN = 1e-4  # a fragment that would push T to or below this ends the pixel's compositing
LOG_TRANSMITTANCE_MIN = math.log(TRANSMITTANCE_MIN)


def _pixel_offsets(tile: torch.Tensor, means2d: torch.Tensor, tiles_x: int, tiles_y: int, tile_size: int):
    """``dx, dy`` ``[R, P]``: pixel centre minus projected mean for every row and pixel of its tile."""
    dtype, device = means2d.dtype, means2d.device
    offs = torch.arange(tile_size, device=device, dtype=dtype) + 0.5
    local = tile % (tiles_x * tiles_y)  # tile id inside its image
    tx = (local % tiles_x).to(dtype) * tile_size - means2d[:, 0]
    ty = (local // tiles_x).to(dtype) * tile_size - means2d[:, 1]
    dx = (tx[:, None, None] + offs[None, None, :]).expand(-1, tile_size, -1).reshape(-1, tile_size * tile_size)
    dy = (ty[:, None, None] + offs[None, :, None]).expand(-1, -1, tile_size).reshape(-1, tile_size * tile_size)
    return dx, dy


def _segment_bounds(tile: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """First and last row ``[R]`` of each row's tile (rows sorted by tile)."""
    first = torch.searchsorted(tile, tile)
    last = torch.searchsorted(tile, tile, right=True) - 1
    return first, last


class CompositeTiles(torch.autograd.Function):
    """``acc [num_tiles, P, F + 1] = sum over rows of (w * f, w)`` scattered to each row's tile."""

    @staticmethod
    def forward(ctx, tile, means2d, conics, opacities, features, num_tiles, tiles_x, tiles_y, tile_size):
        # tile [R] sorted, means2d [R, 2], conics [R, 3], opacities [R], features [R, F]
        dx, dy = _pixel_offsets(tile, means2d, tiles_x, tiles_y, tile_size)  # [R, P]
        a, b, c = conics[:, 0:1], conics[:, 1:2], conics[:, 2:3]
        sigma = dx * (0.5 * a * dx + b * dy) + (0.5 * c) * dy * dy
        vis = opacities[:, None] * torch.exp(-sigma)  # [R, P]
        valid = vis >= ALPHA_MIN
        alpha = torch.where(valid, vis.clamp(max=ALPHA_MAX), torch.zeros_like(vis))
        log_t = torch.log1p(-alpha).double()  # float64: the scan runs over all tiles of the chunk
        scan = torch.cumsum(log_t, 0)
        first, last = _segment_bounds(tile)
        log_t_incl = scan - (scan[first] - log_t[first])  # within the tile, inclusive
        log_t_excl = log_t_incl - log_t
        included = log_t_incl > LOG_TRANSMITTANCE_MIN
        t_used = torch.exp(log_t_excl).to(alpha.dtype) * included  # T_i where the row counts, else 0
        weight = alpha * t_used  # [R, P]
        fext = torch.cat([features, torch.ones_like(features[:, :1])], -1)  # [R, F + 1]
        acc = torch.zeros(num_tiles, weight.shape[1], fext.shape[1], dtype=weight.dtype, device=weight.device)
        acc.index_add_(0, tile, weight[:, :, None] * fext[:, None, :])
        vis_gate = torch.where(valid & (vis < ALPHA_MAX), vis, torch.zeros_like(vis))  # d alpha / d vis = 1 there
        ctx.save_for_backward(tile, means2d, conics, opacities, fext, alpha, weight, t_used, vis_gate, first, last)
        ctx.grid = (tiles_x, tiles_y, tile_size)
        return acc

    @staticmethod
    def backward(ctx, grad_acc):
        tile, means2d, conics, opacities, fext, alpha, weight, t_used, vis_gate, first, last = ctx.saved_tensors
        tiles_x, tiles_y, tile_size = ctx.grid
        g_rows = grad_acc[tile]  # [R, P, F + 1]
        fdot = torch.bmm(g_rows, fext[:, :, None])[..., 0]  # [R, P]: f . gC + gA
        grad_features = torch.bmm(weight[:, None, :], g_rows)[:, 0, :-1]  # [R, F]
        s = (weight * fdot).double()
        scan = torch.cumsum(s, 0)
        suffix = (scan[last] - scan).to(alpha.dtype)  # sum over later rows of the same tile
        d_alpha = t_used * fdot - suffix / (1.0 - alpha)
        d_vis = d_alpha * vis_gate  # = dL/dvis * vis
        grad_opacities = d_vis.sum(1) / opacities
        dx, dy = _pixel_offsets(tile, means2d, tiles_x, tiles_y, tile_size)
        d_sigma = -d_vis  # dL/dsigma
        moments = torch.stack([dx * dx, dx * dy, dy * dy, dx, dy], -1)  # [R, P, 5]
        sums = torch.bmm(d_sigma[:, None, :], moments)[:, 0]  # [R, 5]
        a, b, c = conics.unbind(-1)
        grad_conics = torch.stack([0.5 * sums[:, 0], sums[:, 1], 0.5 * sums[:, 2]], -1)
        grad_means = -torch.stack([a * sums[:, 3] + b * sums[:, 4], b * sums[:, 3] + c * sums[:, 4]], -1)
        return None, grad_means, grad_conics, grad_opacities, grad_features, None, None, None, None
