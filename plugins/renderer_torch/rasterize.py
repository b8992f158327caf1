"""Tile binning and front-to-back alpha compositing of projected Gaussians (vectorized).

Binning: every visible (pose, Gaussian) pair is duplicated once per tile its alpha >= 1/255 box
touches, and the duplicates are sorted once by the key ``(pose, tile) * M + depth rank``. Each
sorted row then evaluates the ``tile_size^2`` pixels of its tile: a ``[rows, P]`` layout in which a
column is one pixel of the row's tile and the rows of one tile are consecutive and in depth order.
Transmittance is the exclusive cumulative sum of ``log(1 - alpha)`` down the rows, restarted at
every tile (segmented scan by subtracting the value at the segment's first row).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .composite import CompositeTiles
from .projection import ProjectedGaussians


@dataclass
class TileIntersections:
    """Sorted (tile, Gaussian) pairs.

    Attributes:
        tile: ``[R]`` global tile id ``pose * tiles_per_image + ty * tiles_x + tx`` (sorted).
        pair: ``[R]`` row of ProjectedGaussians.
        tiles_x, tiles_y: tile grid of one image.
    """

    tile: torch.Tensor
    pair: torch.Tensor
    tiles_x: int
    tiles_y: int


@torch.no_grad()
def bin_tiles(proj: ProjectedGaussians, width: int, height: int, tile_size: int) -> TileIntersections:
    """Duplicate each projected Gaussian per touched tile and sort by (pose, tile, depth)."""
    tiles_x = (width + tile_size - 1) // tile_size
    tiles_y = (height + tile_size - 1) // tile_size
    device = proj.depths.device
    m = len(proj)
    if m == 0:
        empty = torch.zeros(0, dtype=torch.long, device=device)
        return TileIntersections(empty, empty, tiles_x, tiles_y)
    mean = proj.means2d.detach()
    ext = proj.extents
    # inclusive pixel ranges whose centres (i + 0.5) lie in [mean - ext, mean + ext] (+1 px slack)
    x0 = torch.floor(mean[:, 0] - ext[:, 0] - 0.5).long().clamp(0, width - 1)
    x1 = torch.ceil(mean[:, 0] + ext[:, 0] - 0.5).long().clamp(0, width - 1)
    y0 = torch.floor(mean[:, 1] - ext[:, 1] - 0.5).long().clamp(0, height - 1)
    y1 = torch.ceil(mean[:, 1] + ext[:, 1] - 0.5).long().clamp(0, height - 1)
    tx0, tx1 = x0 // tile_size, x1 // tile_size
    ty0, ty1 = y0 // tile_size, y1 // tile_size
    nx = tx1 - tx0 + 1
    ny = ty1 - ty0 + 1
    counts = nx * ny  # [M]
    pair = torch.repeat_interleave(torch.arange(m, device=device), counts)  # [R]
    first = torch.cumsum(counts, 0) - counts
    local = torch.arange(pair.shape[0], device=device) - first[pair]
    tx = tx0[pair] + local % nx[pair]
    ty = ty0[pair] + local // nx[pair]
    tile = proj.pose_index[pair] * (tiles_x * tiles_y) + ty * tiles_x + tx
    depth_rank = torch.empty(m, dtype=torch.long, device=device)
    depth_rank[torch.argsort(proj.depths.detach(), stable=True)] = torch.arange(m, device=device)
    key = tile * m + depth_rank[pair]
    order = torch.argsort(key)
    return TileIntersections(tile[order], pair[order], tiles_x, tiles_y)


def _chunks(tile: torch.Tensor, max_rows: int) -> list[tuple[int, int]]:
    """Row ranges ``[start, end)`` of at most ``max_rows`` rows (or one tile) that never split a tile."""
    n = int(tile.shape[0])
    if n <= max_rows:
        return [(0, n)] if n else []
    starts = torch.nonzero(torch.diff(tile, prepend=tile[:1] - 1)).flatten()  # first row of each tile
    bounds = []
    start = 0
    while start < n:
        limit = start + max_rows
        if limit >= n:
            end = n
        else:
            idx = int(torch.searchsorted(starts, torch.tensor(limit, device=tile.device), right=True)) - 1
            end = int(starts[idx])
            if end <= start:  # a single tile larger than max_rows: take it whole
                nxt = idx + 1
                end = int(starts[nxt]) if nxt < starts.shape[0] else n
        bounds.append((start, end))
        start = end
    return bounds


def rasterize(
    proj: ProjectedGaussians,
    num_poses: int,
    width: int,
    height: int,
    background: torch.Tensor,  # [3]
    tile_size: int,
    chunk_elements: int,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Composite front to back: rgb ``[B, H, W, 3]``, expected depth ``[B, H, W]``, alpha ``[B, H, W]``."""
    isect = bin_tiles(proj, width, height, tile_size)
    tiles_x, tiles_y = isect.tiles_x, isect.tiles_y
    P = tile_size * tile_size
    dtype, device = proj.means2d.dtype, proj.means2d.device
    features = torch.cat([proj.colors, proj.depths[:, None]], -1)  # [M, 4]
    acc = torch.zeros(num_poses * tiles_x * tiles_y, P, 5, dtype=dtype, device=device)
    max_rows = max(1, chunk_elements // P)
    for start, end in _chunks(isect.tile, max_rows):
        tile = isect.tile[start:end]
        pair = isect.pair[start:end]
        acc = acc + CompositeTiles.apply(
            tile, proj.means2d[pair], proj.conics[pair], proj.opacities[pair], features[pair],
            acc.shape[0], tiles_x, tiles_y, tile_size,
        )
    img = acc.reshape(num_poses, tiles_y, tiles_x, tile_size, tile_size, 5)
    img = img.permute(0, 1, 3, 2, 4, 5).reshape(num_poses, tiles_y * tile_size, tiles_x * tile_size, 5)
    img = img[:, :height, :width]
    alpha = img[..., 4]
    rgb = img[..., :3] + (1.0 - alpha)[..., None] * background
    has = alpha > 1e-6
    depth = torch.where(has, img[..., 3] / torch.where(has, alpha, torch.ones_like(alpha)), torch.zeros_like(alpha))
    return rgb, depth, alpha
