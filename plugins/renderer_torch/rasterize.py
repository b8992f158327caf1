"""Tile binning and blocked front-to-back compositing of projected Gaussians (vectorized).

Binning: every visible (pose, Gaussian) pair is duplicated once per tile its alpha >= 1/255 box
touches, rows whose ellipse misses the tile's pixel centres are dropped, and the rest are sorted
once by the key ``(pose, tile) * M + depth rank``.
Compositing: the non-empty tiles are ordered by their number of Gaussians and cut into blocks of
tiles with similar counts (little padding) and bounded size (bounded memory); each block is a dense
``[tiles, K, pixels]`` problem; :class:`CompositeBlocks` solves all blocks in one autograd node.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .composite import CompositeBlocks, tile_basis
from .projection import ProjectedGaussians

PADDING_RATIO = 0.7  # a block's tiles hold at least this fraction of its largest tile's Gaussians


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
def _ellipse_touches_tile(
    proj: ProjectedGaussians, pair: torch.Tensor, x0: torch.Tensor, y0: torch.Tensor, tile_size: int
) -> torch.Tensor:
    """``[R]`` bool: does the alpha >= 1/255 ellipse of Gaussian ``pair`` reach a pixel centre of the tile at (x0, y0)?

    The minimum of ``sigma = d^T conic d / 2`` over the rectangle of the tile's pixel centres is 0
    when the mean is inside, else it lies on one of the four edges, where sigma is a 1D quadratic
    minimised in closed form. Conservative by a small slack (float rounding).
    """
    table = torch.cat([proj.means2d.detach(), proj.conics.detach(), torch.log(255.0 * proj.opacities.detach())[:, None]], -1)
    mx, my, a, b, c, limit = table.index_select(0, pair).unbind(-1)  # sigma <= limit where alpha >= 1/255
    lo_x = x0.to(mx.dtype) + 0.5 - mx  # pixel-centre rectangle relative to the mean
    lo_y = y0.to(mx.dtype) + 0.5 - my
    hi_x = lo_x + (tile_size - 1)
    hi_y = lo_y + (tile_size - 1)

    def sigma(dx, dy):
        return 0.5 * (a * dx * dx + c * dy * dy) + b * dx * dy

    best = torch.full_like(mx, float("inf"))
    for dx in (lo_x, hi_x):  # vertical edges: minimise over dy
        best = torch.minimum(best, sigma(dx, torch.maximum(torch.minimum(-b * dx / c, hi_y), lo_y)))
    for dy in (lo_y, hi_y):  # horizontal edges: minimise over dx
        best = torch.minimum(best, sigma(torch.maximum(torch.minimum(-b * dy / a, hi_x), lo_x), dy))
    inside = (lo_x <= 0) & (hi_x >= 0) & (lo_y <= 0) & (hi_y >= 0)
    return inside | (best <= limit * (1 + 1e-5) + 1e-5)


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
    depth_rank = torch.empty(m, dtype=torch.long, device=device)
    depth_rank[torch.argsort(proj.depths.detach(), stable=True)] = torch.arange(m, device=device)
    first = torch.cumsum(counts, 0) - counts
    base_tile = proj.pose_index * (tiles_x * tiles_y) + ty0 * tiles_x + tx0  # first tile of each box
    per_pair = torch.stack([first, nx, base_tile, depth_rank, tx0, ty0], -1)  # [M, 6], gathered once per row
    pair = torch.repeat_interleave(torch.arange(m, device=device), counts)  # [R]
    first_r, nx_r, base_r, rank_r, tx0_r, ty0_r = per_pair.index_select(0, pair).unbind(-1)
    local = torch.arange(pair.shape[0], device=device) - first_r  # index inside the box, row-major
    # local // nx in floating point: exact for these small integers and much faster than integer division
    row_in_box = torch.floor(local.to(torch.float64) / nx_r.to(torch.float64)).long()
    col_in_box = local - row_in_box * nx_r
    # the ellipse test only pays off for boxes over several tiles: a single-tile box that misses
    # every pixel centre only adds a slot whose alpha is 0 everywhere
    touches = torch.ones_like(pair, dtype=torch.bool)
    multi = (counts > 1).index_select(0, pair).nonzero()[:, 0]
    touches[multi] = _ellipse_touches_tile(
        proj, pair[multi], (tx0_r[multi] + col_in_box[multi]) * tile_size, (ty0_r[multi] + row_in_box[multi]) * tile_size, tile_size
    )
    pair, rank_r = pair[touches], rank_r[touches]
    tile = (base_r + row_in_box * tiles_x + col_in_box)[touches]
    key = tile * m + rank_r
    if (tiles_x * tiles_y) * (int(proj.pose_index.max()) + 1) * m < 2**31:
        key = key.int()  # 32-bit keys sort about twice as fast for large R
    order = torch.argsort(key)
    return TileIntersections(tile[order], pair[order], tiles_x, tiles_y)


def _blocks(counts_sorted: np.ndarray, tile_pixels: int, max_elements: int) -> list[tuple[int, int]]:
    """``[start, end)`` ranges of tiles (sorted by decreasing count) forming the compositing blocks."""
    n = len(counts_sorted)
    neg = -counts_sorted
    bounds, start = [], 0
    while start < n:
        k = int(counts_sorted[start])
        by_size = max(1, max_elements // (k * tile_pixels))
        by_padding = int(np.searchsorted(neg, -PADDING_RATIO * k, side="right"))
        end = min(n, start + by_size, max(by_padding, start + 1))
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
    num_tiles = num_poses * tiles_x * tiles_y
    P = tile_size * tile_size
    dtype, device = proj.means2d.dtype, proj.means2d.device
    basis = tile_basis(tile_size, dtype, device)  # [P, 6]
    # everything a slot needs per Gaussian in one table, plus a last row for padding slots
    # (opacity exp(-1e4) = 0): one gather for all blocks
    table = torch.cat(
        [proj.means2d, proj.conics, torch.log(proj.opacities)[:, None], proj.colors, proj.depths[:, None],
         torch.ones_like(proj.depths[:, None])], -1,
    )  # [M, 11]
    padding_row = torch.zeros(1, table.shape[1], dtype=dtype, device=device)
    padding_row[0, 5] = -1e4
    table = torch.cat([table, padding_row])

    with torch.no_grad():
        counts = torch.bincount(isect.tile, minlength=num_tiles)  # [num_tiles]
        first = torch.cumsum(counts, 0) - counts
        tile_order = torch.argsort(counts, descending=True, stable=True)
        counts_sorted = counts[tile_order].cpu().numpy()
        nonempty = int((counts_sorted > 0).sum())
        pair_or_pad = torch.cat([isect.pair, torch.tensor([len(proj)], device=device)])  # index R: the padding row
        local = tile_order % (tiles_x * tiles_y)
        centres = torch.stack([(local % tiles_x).to(dtype), (local // tiles_x).to(dtype)], -1) * tile_size + 0.5 * tile_size
    blocks = _blocks(counts_sorted[:nonempty], P, chunk_elements)
    with torch.no_grad():
        slot_rows, shapes = [], []
        for start, end in blocks:
            tiles = tile_order[start:end]  # [T]
            k = int(counts_sorted[start])
            slot = torch.arange(k, device=device)
            rows = first[tiles][:, None] + slot[None, :]  # [T, K]
            slot_rows.append(torch.where(slot[None, :] < counts[tiles][:, None], rows, len(isect.pair)).reshape(-1))
            shapes.append((end - start, k))
        if slot_rows:
            pair = pair_or_pad.index_select(0, torch.cat(slot_rows))  # [S]: Gaussian of every slot
            block_t = torch.tensor([t for t, _ in shapes], device=device)
            block_k = torch.tensor([k for _, k in shapes], device=device)
            slots_per_tile = torch.repeat_interleave(block_k, block_t)  # [nonempty]: K of the tile's block
            slot_tile = torch.repeat_interleave(torch.arange(nonempty, device=device), slots_per_tile)  # [S]
    acc = torch.zeros(num_tiles, P, 5, dtype=dtype, device=device)
    if shapes:
        g = table.index_select(0, pair)  # [S, 11], one gather for all blocks
        out = CompositeBlocks.apply(g, centres[slot_tile], basis, shapes)  # [nonempty, P, 5]
        acc = acc.index_copy(0, tile_order[:nonempty], out)
    img = acc.reshape(num_poses, tiles_y, tiles_x, tile_size, tile_size, 5)
    img = img.permute(0, 1, 3, 2, 4, 5).reshape(num_poses, tiles_y * tile_size, tiles_x * tile_size, 5)
    img = img[:, :height, :width]
    alpha = img[..., 4]
    rgb = img[..., :3] + (1.0 - alpha)[..., None] * background
    has = alpha > 1e-6
    depth = torch.where(has, img[..., 3] / torch.where(has, alpha, torch.ones_like(alpha)), torch.zeros_like(alpha))
    return rgb, depth, alpha
