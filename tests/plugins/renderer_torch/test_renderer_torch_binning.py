"""Tile binning of renderer_torch, function by function, against brute force."""

from __future__ import annotations

import pytest
import torch

from lsgsfw_plugins.renderer_torch.projection import ProjectedGaussians
from lsgsfw_plugins.renderer_torch.rasterize import _ellipse_touches_tile, bin_tiles
from lsgsfw_plugins.renderer_torch.sorting import argsort_distinct, depth_order, sort_distinct, stable_argsort_small


def random_ellipses(n: int, seed: int, size: float = 40.0) -> ProjectedGaussians:
    """``n`` screen-space Gaussians over a ``size`` px square: thin, tilted, round, large and small."""
    g = torch.Generator().manual_seed(seed)
    angle = torch.rand(n, generator=g) * 3.1416
    sx = torch.exp(torch.rand(n, generator=g) * 3.5 - 1.0)  # 0.37 .. 12 px
    sy = sx * torch.exp(-torch.rand(n, generator=g) * 3.0)  # aspect up to 20
    c, s = torch.cos(angle), torch.sin(angle)
    rot = torch.stack([torch.stack([c, -s], -1), torch.stack([s, c], -1)], -2)
    cov = rot @ torch.diag_embed(torch.stack([sx * sx, sy * sy], -1)) @ rot.transpose(1, 2) + 0.3 * torch.eye(2)
    inv = torch.linalg.inv(cov)
    opac = 0.02 + 0.98 * torch.rand(n, generator=g)
    r2 = 2.0 * torch.log(opac * 255.0)
    return ProjectedGaussians(
        pose_index=torch.zeros(n, dtype=torch.long),
        gaussian_index=torch.arange(n),
        means2d=(torch.rand(n, 2, generator=g) * 1.4 - 0.2) * size,
        conics=torch.stack([inv[:, 0, 0], inv[:, 0, 1], inv[:, 1, 1]], -1),
        depths=torch.randint(1, 6, (n,), generator=g).float(),  # many equal depths
        opacities=opac,
        colors=torch.rand(n, 3, generator=g),
        extents=(r2[:, None] * torch.stack([cov[:, 0, 0], cov[:, 1, 1]], -1)).sqrt(),
    )


def sigma_at(proj: ProjectedGaussians, px: torch.Tensor, py: torch.Tensor) -> torch.Tensor:
    """``[M, ...]`` Mahalanobis half-distance of every Gaussian at the points ``px, py`` ``[...]``."""
    a, b, c = (v.reshape(-1, *[1] * px.dim()) for v in proj.conics.unbind(-1))
    dx = px - proj.means2d[:, 0].reshape(-1, *[1] * px.dim())
    dy = py - proj.means2d[:, 1].reshape(-1, *[1] * px.dim())
    return 0.5 * (a * dx * dx + c * dy * dy) + b * dx * dy


def ellipse_rows(proj: ProjectedGaussians) -> torch.Tensor:
    a, b, c = proj.conics.unbind(-1)
    limit = torch.log(255.0 * proj.opacities)
    return torch.stack([proj.means2d[:, 0], proj.means2d[:, 1], 0.5 * a, b, 0.5 * c, -b / c, -b / a, limit])  # [8, M]


@pytest.mark.parametrize("tile_size", [4, 8, 16])
def test_ellipse_tile_test_is_conservative_and_tight(tile_size):
    proj = random_ellipses(400, seed=tile_size)
    rows = ellipse_rows(proj)
    limit = rows[7]
    for x0, y0 in [(0, 0), (8, 16), (24, 8), (32, 32), (-8, 40)]:
        touches = _ellipse_touches_tile(rows, torch.full((400,), float(x0)), torch.full((400,), float(y0)), tile_size)
        centres = torch.arange(tile_size) + 0.5
        pixel_sigma = sigma_at(proj, x0 + centres[None, :], y0 + centres[:, None]).flatten(1)  # [M, P]
        reaches_a_pixel = (pixel_sigma <= limit[:, None]).any(1)
        assert not (reaches_a_pixel & ~touches).any(), "a Gaussian that reaches a pixel centre was dropped"
        # tight: the test passes only where the ellipse meets the rectangle of pixel centres
        fine = torch.linspace(0.5, tile_size - 0.5, 120)
        rect_min = sigma_at(proj, x0 + fine[None, :], y0 + fine[:, None]).flatten(1).amin(1)
        assert (touches <= (rect_min <= limit * 1.001 + 0.01)).all(), "the test keeps Gaussians far from the tile"
        assert touches.sum() > 0


def test_bin_tiles_lists_every_touching_gaussian_in_depth_order():
    proj = random_ellipses(300, seed=3)
    width, height, tile_size = 40, 37, 8  # not a tile multiple
    isect = bin_tiles(proj, 1, width, height, tile_size)
    limit = torch.log(255.0 * proj.opacities)
    ys, xs = torch.meshgrid(torch.arange(height) + 0.5, torch.arange(width) + 0.5, indexing="ij")
    sigma = sigma_at(proj, xs, ys)  # [M, H, W]
    stable_depth = torch.argsort(proj.depths, stable=True)
    for tile in range(isect.tiles_x * isect.tiles_y):
        ty, tx = divmod(tile, isect.tiles_x)
        block = sigma[:, ty * tile_size : (ty + 1) * tile_size, tx * tile_size : (tx + 1) * tile_size]
        needed = set((block.flatten(1) <= limit[:, None]).any(1).nonzero()[:, 0].tolist())
        listed = isect.pair[isect.tile == tile].tolist()
        assert needed <= set(listed), f"tile {tile}: missing {needed - set(listed)}"
        assert len(set(listed)) == len(listed)
        # front to back, equal depths in index order (as the reference renderer's stable sort)
        assert listed == [i for i in stable_depth.tolist() if i in set(listed)]
    assert (isect.tile[1:] >= isect.tile[:-1]).all()


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_depth_order_is_the_stable_sort(dtype):
    depths = torch.tensor([3.0, 1.0, 2.0, 1.0, 3.0, 0.5, 2.0, 1.0], dtype=dtype)
    assert depth_order(depths).tolist() == torch.argsort(depths, stable=True).tolist() == [5, 1, 3, 7, 2, 6, 0, 4]
    many = torch.rand(5000, dtype=dtype).mul_(100).round_().add_(0.01)  # ties and distinct values
    assert torch.equal(depth_order(many), torch.argsort(many, stable=True))


@pytest.mark.parametrize("dtype", [torch.int32, torch.int64])
def test_argsort_distinct_sorts(dtype):
    keys = torch.randperm(10_000).to(dtype) * 7 - 3000
    order = argsort_distinct(keys)
    assert order.dtype == torch.long
    assert torch.equal(keys[order], torch.sort(keys).values)
    assert torch.equal(sort_distinct(keys), torch.sort(keys).values)


@pytest.mark.parametrize("bound", [300, 2**15, 2**20])  # the radix path (16-bit) and the distinct-key path
def test_stable_argsort_small_is_the_stable_sort(bound):
    values = torch.randint(0, bound, (20_000,)).float()  # many repeats: stability matters
    order = stable_argsort_small(values, bound)
    assert order.dtype == torch.long
    assert torch.equal(order, torch.argsort(values, stable=True))
