"""Front-to-back compositing of tiles in PyTorch: the readable twin of gsplat's CUDA forward kernel.

gsplat 1.5.3 has no pure-PyTorch compositing that runs without CUDA: its
``_torch_impl._rasterize_to_pixels`` calls the CUDA ``rasterize_to_indices_in_range`` and nerfacc.
This module follows ``gsplat/cuda/csrc/RasterizeToPixels3DGSFwd.cu`` step by step, per pixel
``(i, j)`` of a tile, over the tile's Gaussians in the order of ``flatten_ids``:

* the pixel centre is ``(j + 0.5, i + 0.5)``; ``sigma = (a dx^2 + c dy^2) / 2 + b dx dy`` with
  ``d = mean - centre`` and the conic ``(a, b, c)``;
* ``alpha = min(0.999, o exp(-sigma))``; a fragment with ``sigma < 0`` or ``alpha < 1/255`` is skipped;
* a fragment whose ``T (1 - alpha)`` would be ``<= 1e-4`` ends the pixel without being drawn;
* ``out = sum alpha T f + T_final background``, ``alpha_out = 1 - T_final``.

All tiles are evaluated at once as ``[tiles, pixels, slots]`` blocks; autograd gives the backward
pass (gsplat's hand-written one computes the same derivatives: none through the 0.999 clamp).
"""

from __future__ import annotations

import torch

ALPHA_MIN = 1.0 / 255.0  # gsplat's ALPHA_THRESHOLD
ALPHA_MAX = 0.999  # gsplat's clamp (renderer=torch: 0.99, see conventions.py)
TRANSMITTANCE_MIN = 1e-4  # a fragment that would bring T to this or below ends the pixel
BLOCK_ELEMENTS = 1 << 21  # tiles x pixels x slots evaluated per block (bounds peak memory)


def rasterize_to_pixels(
    means2d: torch.Tensor,  # [I, N, 2]
    conics: torch.Tensor,  # [I, N, 3]
    colors: torch.Tensor,  # [I, N, F]
    opacities: torch.Tensor,  # [I, N]
    width: int,
    height: int,
    tile_size: int,
    isect_offsets: torch.Tensor,  # [I, tile_height, tile_width] int
    flatten_ids: torch.Tensor,  # [M] indices into I x N, depth-sorted within each tile
    backgrounds: torch.Tensor | None = None,  # [I, F]
) -> tuple[torch.Tensor, torch.Tensor]:
    """(``render_colors [I, H, W, F]``, ``render_alphas [I, H, W, 1]``), as gsplat's ``rasterize_to_pixels``."""
    I, N, F = colors.shape
    tile_height, tile_width = isect_offsets.shape[-2:]
    num_tiles = I * tile_height * tile_width
    starts = isect_offsets.reshape(-1).long()  # [tiles]
    ends = torch.cat([starts[1:], starts.new_tensor([flatten_ids.shape[0]])])
    counts = ends - starts
    slots = int(counts.max()) if num_tiles else 0
    P = tile_size * tile_size
    if slots == 0:
        out = colors.new_zeros(num_tiles, P, F)
        alpha = colors.new_zeros(num_tiles, P)
    else:
        table = _tile_table(starts, counts, slots, flatten_ids)  # [tiles, slots]
        rows = (
            means2d.reshape(I * N, 2), conics.reshape(I * N, 3), opacities.reshape(I * N), colors.reshape(I * N, F),
        )
        centres = _pixel_centres(num_tiles, tile_width, tile_height, tile_size, colors.dtype, colors.device)  # [tiles, P, 2]
        per_block = max(1, BLOCK_ELEMENTS // (P * slots))
        outs, alphas = [], []
        for first in range(0, num_tiles, per_block):
            block = slice(first, first + per_block)
            o, a = _composite_block(rows, table[block], centres[block])
            outs.append(o)
            alphas.append(a)
        out, alpha = torch.cat(outs), torch.cat(alphas)
    if backgrounds is not None:
        tiles_per_image = tile_height * tile_width
        out = out + (1.0 - alpha)[..., None] * backgrounds.repeat_interleave(tiles_per_image, 0)[:, None, :]
    return _untile(out, I, tile_height, tile_width, tile_size, height, width), _untile(alpha[..., None], I, tile_height, tile_width, tile_size, height, width)


def _tile_table(starts: torch.Tensor, counts: torch.Tensor, slots: int, flatten_ids: torch.Tensor) -> torch.Tensor:
    """``[tiles, slots]`` rows of ``I x N`` in each tile's compositing order; -1 pads the shorter tiles."""
    k = torch.arange(slots, device=starts.device)
    position = starts[:, None] + k[None]
    filled = k[None] < counts[:, None]
    ids = flatten_ids.long()[position.clamp(max=max(flatten_ids.shape[0] - 1, 0))]
    return torch.where(filled, ids, torch.full_like(ids, -1))


def _pixel_centres(num_tiles: int, tile_width: int, tile_height: int, tile_size: int, dtype, device) -> torch.Tensor:
    """``[tiles, P, 2]`` (x, y) pixel centres ``(j + 0.5, i + 0.5)`` of every tile, pixels row-major."""
    tile = torch.arange(num_tiles, device=device) % (tile_width * tile_height)
    origin = torch.stack([tile % tile_width, tile // tile_width], -1).to(dtype) * tile_size  # [tiles, 2]
    offs = torch.arange(tile_size, dtype=dtype, device=device) + 0.5
    local = torch.stack([offs.repeat(tile_size), offs.repeat_interleave(tile_size)], -1)  # [P, 2]
    return origin[:, None, :] + local[None]


def _composite_block(rows, table: torch.Tensor, centres: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(``out [T, P, F]``, ``alpha [T, P]``) of the tiles of ``table [T, K]`` at ``centres [T, P, 2]``."""
    means2d, conics, opacities, colors = rows
    filled = table >= 0
    ids = table.clamp_min(0)
    # padding slots read row 0, which may be a culled Gaussian with non-finite projections: they
    # are zeroed before any op whose derivative could turn them into NaN gradients
    pad = ~filled[..., None]
    delta = means2d[ids].masked_fill(pad, 0.0)[:, None, :, :] - centres[:, :, None, :]  # [T, P, K, 2] mean - pixel centre
    conic = conics[ids].masked_fill(pad, 0.0)[:, None]  # [T, 1, K, 3]
    dx, dy = delta[..., 0], delta[..., 1]
    sigma = 0.5 * (conic[..., 0] * dx * dx + conic[..., 2] * dy * dy) + conic[..., 1] * dx * dy  # [T, P, K]
    alpha = torch.clamp(opacities[ids][:, None] * torch.exp(-sigma), max=ALPHA_MAX)
    drawn = filled[:, None] & (sigma >= 0) & (alpha >= ALPHA_MIN)
    alpha = torch.where(drawn, alpha, torch.zeros_like(alpha))
    log_after = torch.cumsum(torch.log1p(-alpha), dim=-1)  # log T after each fragment
    # T is non-increasing along the slots, so "this fragment and all before it keep T above 1e-4"
    # is the test on T after it: the first fragment failing it ends the pixel, undrawn
    alive = log_after > torch.log(torch.tensor(TRANSMITTANCE_MIN, dtype=alpha.dtype))
    weight = torch.where(alive, alpha * torch.exp(log_after - torch.log1p(-alpha)), torch.zeros_like(alpha))  # alpha T_before
    out = torch.einsum("tpk,tkf->tpf", weight, colors[ids])
    return out, weight.sum(-1)


def _untile(tiles: torch.Tensor, I: int, tile_height: int, tile_width: int, tile_size: int, height: int, width: int) -> torch.Tensor:
    """``[I, H, W, F]`` image of per-tile pixels ``[I * tile_height * tile_width, P, F]``, cropped to the image."""
    F = tiles.shape[-1]
    grid = tiles.reshape(I, tile_height, tile_width, tile_size, tile_size, F).permute(0, 1, 3, 2, 4, 5)
    return grid.reshape(I, tile_height * tile_size, tile_width * tile_size, F)[:, :height, :width]
