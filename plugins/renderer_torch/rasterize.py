"""Tile binning and blocked front-to-back compositing of projected Gaussians (vectorized).

Binning: every visible (pose, Gaussian) pair is duplicated once per tile its alpha >= 1/255 box
touches, rows whose ellipse misses the tile's pixel centres are dropped, and the rest are sorted
once by the key ``(pose, tile) * M + depth rank``.
Compositing: the non-empty tiles are ordered by their number of Gaussians and cut into blocks of
tiles with similar counts (little padding) and bounded size (bounded memory); each block is a dense
``[tiles, pixels, K]`` problem; :class:`CompositeBlocks` solves all blocks in one autograd node.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .composite import CompositeBlocks, tile_basis
from .projection import ProjectedGaussians
from .sorting import depth_order, stable_argsort_small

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


def _nearest_in_interval(lo: torch.Tensor, length: int) -> torch.Tensor:
    """The point of ``[lo, lo + length]`` nearest to 0."""
    return lo - lo.clamp(-length, 0)


@torch.no_grad()
def _ellipse_touches_tile(rows: torch.Tensor, x0: torch.Tensor, y0: torch.Tensor, tile_size: int) -> torch.Tensor:
    """``[R]`` bool: does the alpha >= 1/255 ellipse reach a pixel centre of the tile at pixel ``(x0, y0)``?

    ``rows [8, R]``: (mean x, mean y, a/2, b, c/2, -b/c, -b/a, limit) per pair, where the ellipse
    is ``sigma = d^T conic d / 2 <= limit``. The minimum of the convex ``sigma`` over the rectangle
    of pixel centres lies on an edge that faces the mean (on none when the mean is inside), so one
    vertical segment (at the nearest x of the rectangle, the mean's own x when it is inside in x)
    and one horizontal segment are searched, each by its closed-form 1D minimum. Conservative by
    a small slack (float rounding).
    """
    mx, my, ha, b, hc, slope_y, slope_x, limit = rows
    span = tile_size - 1
    lo_x = x0 + 0.5 - mx  # pixel-centre rectangle relative to the mean
    lo_y = y0 + 0.5 - my
    dx = _nearest_in_interval(lo_x, span)  # vertical segment x = dx, dy free in the rectangle
    dy = torch.clamp(slope_y * dx, lo_y, lo_y + span)
    best = dx * (ha * dx + b * dy) + hc * dy * dy
    dy = _nearest_in_interval(lo_y, span)  # horizontal segment
    dx = torch.clamp(slope_x * dy, lo_x, lo_x + span)
    best = torch.minimum(best, dx * (ha * dx + b * dy) + hc * dy * dy)
    return best <= limit * (1 + 1e-5) + 1e-5


@torch.no_grad()
def bin_tiles(proj: ProjectedGaussians, num_poses: int, width: int, height: int, tile_size: int) -> TileIntersections:
    """Duplicate each projected Gaussian per touched tile and sort by (pose, tile, depth).

    The Gaussians are first put in depth order and their boxes expanded in that order, so that
    after the ellipse test one stable sort by tile leaves each tile's list front to back.
    """
    tiles_x = (width + tile_size - 1) // tile_size
    tiles_y = (height + tile_size - 1) // tile_size
    device = proj.depths.device
    m = len(proj)
    if m == 0:
        empty = torch.zeros(0, dtype=torch.long, device=device)
        return TileIntersections(empty, empty, tiles_x, tiles_y)
    by_depth = depth_order(proj.depths.detach())  # [M]: Gaussian of each rank
    mean = proj.means2d.detach().t().index_select(1, by_depth)  # [2, M] rows
    ext = proj.extents.t().index_select(1, by_depth)
    # inclusive pixel ranges whose centres (i + 0.5) lie in [mean - ext, mean + ext] (+1 px slack)
    x0 = torch.floor(mean[0] - ext[0] - 0.5).long().clamp(0, width - 1)
    x1 = torch.ceil(mean[0] + ext[0] - 0.5).long().clamp(0, width - 1)
    y0 = torch.floor(mean[1] - ext[1] - 0.5).long().clamp(0, height - 1)
    y1 = torch.ceil(mean[1] + ext[1] - 0.5).long().clamp(0, height - 1)
    tx0, ty0 = x0 // tile_size, y0 // tile_size
    nx = x1 // tile_size - tx0 + 1
    counts = nx * (y1 // tile_size - ty0 + 1)  # [M] tiles per box
    base_tile = proj.pose_index.index_select(0, by_depth) * (tiles_x * tiles_y) + ty0 * tiles_x + tx0
    a, b, c = proj.conics.detach().t().index_select(1, by_depth)
    limit = torch.log(255.0 * proj.opacities.detach().index_select(0, by_depth))  # sigma <= limit: alpha >= 1/255
    num_rows = int(counts.sum())
    num_tiles = num_poses * tiles_x * tiles_y
    # every per-row quantity as a row of one float matrix [14, R] (contiguous rows, one repeat
    # for all); the integers in it are exact below 2^24
    fd = torch.float32 if max(num_rows, m, num_tiles) < 2**24 else torch.float64
    first = torch.cumsum(counts, 0) - counts
    per_box = torch.stack([
        mean[0].to(fd), mean[1].to(fd), 0.5 * a, b, 0.5 * c, -b / c, -b / a, limit,
        first.to(fd), nx.to(fd), tx0.to(fd), ty0.to(fd), base_tile.to(fd), torch.arange(m, dtype=fd, device=device),
    ])
    rows = torch.repeat_interleave(per_box, counts, dim=1, output_size=num_rows)  # boxes in depth order
    first_r, nx_r, tx0_r, ty0_r, base_r, rank_r = rows[8:]
    local = torch.arange(num_rows, dtype=fd, device=device).sub_(first_r)  # index inside the box, row-major
    row_in_box = torch.floor(local / nx_r)  # exact: local < nx ny is a small integer
    col_in_box = local.sub_(row_in_box * nx_r)
    touches = _ellipse_touches_tile(
        rows[:8], (tx0_r + col_in_box).mul_(tile_size), (ty0_r + row_in_box).mul_(tile_size), tile_size
    ).nonzero()[:, 0]
    tile = row_in_box.mul_(tiles_x).add_(col_in_box).add_(base_r).index_select(0, touches)
    rank = rank_r.index_select(0, touches)
    # the rows are in depth order, so a stable sort by tile alone gives (tile, depth) order
    order = stable_argsort_small(tile, num_tiles)
    tile, rank = tile.index_select(0, order).long(), rank.index_select(0, order).long()
    return TileIntersections(tile, by_depth.index_select(0, rank), tiles_x, tiles_y)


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
    isect = bin_tiles(proj, num_poses, width, height, tile_size)
    tiles_x, tiles_y = isect.tiles_x, isect.tiles_y
    num_tiles = num_poses * tiles_x * tiles_y
    P = tile_size * tile_size
    dtype, device = proj.means2d.dtype, proj.means2d.device
    basis = tile_basis(tile_size, dtype, device)  # [P, 6]
    # everything a slot needs per Gaussian in one attribute-major table [11, M + 1], whose last
    # column is for padding slots (opacity exp(-1e4) = 0): one gather for all blocks
    table = torch.cat(
        [proj.means2d.t(), proj.conics.t(), torch.log(proj.opacities)[None], proj.colors.t(), proj.depths[None],
         torch.ones_like(proj.depths[None])]
    )
    padding_column = torch.zeros(table.shape[0], 1, dtype=dtype, device=device)
    padding_column[5] = -1e4
    table = torch.cat([table, padding_column], 1)

    with torch.no_grad():
        counts = torch.bincount(isect.tile, minlength=num_tiles)  # [num_tiles]
        first = torch.cumsum(counts, 0) - counts
        tile_order = torch.argsort(counts, descending=True, stable=True)
        counts_sorted = counts[tile_order].cpu().numpy()
        nonempty = int((counts_sorted > 0).sum())
        pair_or_pad = torch.cat([isect.pair, torch.tensor([len(proj)], device=device)])  # index R: the padding row
        local = tile_order % (tiles_x * tiles_y)
        centres = torch.stack([(local % tiles_x).to(dtype), (local // tiles_x).to(dtype)]) * tile_size + 0.5 * tile_size  # [2, tiles]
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
        g = table.index_select(1, pair)  # [11, S], one gather for all blocks
        out = CompositeBlocks.apply(g, centres.index_select(1, slot_tile), basis, shapes)  # [nonempty, P, 5]
        acc = acc.index_copy(0, tile_order[:nonempty], out)
    img = acc.reshape(num_poses, tiles_y, tiles_x, tile_size, tile_size, 5)
    img = img.permute(0, 1, 3, 2, 4, 5).reshape(num_poses, tiles_y * tile_size, tiles_x * tile_size, 5)
    img = img[:, :height, :width]
    alpha = img[..., 4]
    rgb = img[..., :3] + (1.0 - alpha)[..., None] * background
    has = alpha > 1e-6
    depth = torch.where(has, img[..., 3] / torch.where(has, alpha, torch.ones_like(alpha)), torch.zeros_like(alpha))
    return rgb, depth, alpha
