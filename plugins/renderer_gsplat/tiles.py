"""Tile intersection of projected Gaussians, vectorised: the same output as gsplat's ``_isect_tiles``.

gsplat 1.5.3's pure-PyTorch ``gsplat.cuda._torch_impl._isect_tiles`` loops over every Gaussian
and tile in Python (0.1 s for 300 visible Gaussians), too slow for the built-in maps. This is the
same computation as tensor ops (a test checks it against gsplat's function): each Gaussian with
positive radii covers the tiles ``floor((mean - radius) / tile) .. ceil((mean + radius) / tile)``
(clamped to the image), and each (Gaussian, tile) pair gets the key
``image << (tile_bits + 32) | tile << 32 | float32 bits of the depth``. Keys are sorted stably:
equal keys keep the Gaussian order, as the CUDA radix sort does, which decides the compositing
order of Gaussians at equal depth (a plane seen from nadir).
"""

from __future__ import annotations

import torch


def isect_tiles(
    means2d: torch.Tensor,  # [I, N, 2]
    radii: torch.Tensor,  # [I, N, 2] int
    depths: torch.Tensor,  # [I, N]
    tile_size: int,
    tile_width: int,
    tile_height: int,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(``tiles_per_gauss [I, N]`` int32, ``isect_ids [M]`` int64 sorted, ``flatten_ids [M]`` int32
    indices into ``I x N``), as ``gsplat.cuda._torch_impl._isect_tiles(..., sort=True)``."""
    I, N = depths.shape
    device = means2d.device
    with torch.no_grad():
        tile_means = means2d.detach() / tile_size
        tile_radii = radii / tile_size
        mins = torch.floor(tile_means - tile_radii).int()
        maxs = torch.ceil(tile_means + tile_radii).int()
        limit = torch.tensor([tile_width, tile_height], dtype=torch.int32, device=device)
        mins = torch.minimum(mins.clamp_min(0), limit)
        maxs = torch.minimum(maxs.clamp_min(0), limit)
        spans = maxs - mins  # [I, N, 2] tiles along x, y
        counts = spans.prod(-1) * (radii > 0).all(-1)  # [I, N]
        flat_counts = counts.reshape(-1).long()
        flatten_ids = torch.repeat_interleave(torch.arange(I * N, device=device), flat_counts)  # [M]
        # position of each pair within its Gaussian's rectangle, rows (y) outer, columns (x) inner
        starts = torch.cumsum(flat_counts, 0) - flat_counts
        local = torch.arange(flatten_ids.shape[0], device=device) - starts[flatten_ids]
        span_x = spans.reshape(-1, 2)[flatten_ids, 0].long()
        tile_x = mins.reshape(-1, 2)[flatten_ids, 0].long() + local % span_x.clamp_min(1)
        tile_y = mins.reshape(-1, 2)[flatten_ids, 1].long() + local // span_x.clamp_min(1)
        tile_ids = tile_y * tile_width + tile_x
        image_ids = flatten_ids // N
        tile_bits = (tile_width * tile_height).bit_length()
        depth_bits = depths.detach().float().reshape(-1)[flatten_ids].view(torch.int32).long() & 0xFFFFFFFF
        isect_ids = (image_ids << (tile_bits + 32)) | (tile_ids << 32) | depth_bits
        isect_ids, order = torch.sort(isect_ids, stable=True)
        return counts.int(), isect_ids, flatten_ids[order].int()
