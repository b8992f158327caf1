"""Pieces of the kernels: the exp series, the binning (every touching pair listed, front to back)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from numba import njit

from compiled_test_support import aerial_view
from lsgsfw_plugins.renderer_compiled import raster_kernels as rk
from lsgsfw_plugins.renderer_compiled.functions import bin_pairs, project
from lsgsfw_plugins.renderer_compiled.renderer import CompiledRenderer


@njit
def _exp_neg_many(values, real):
    out = np.empty_like(values)
    for i in range(values.shape[0]):
        out[i] = rk._exp_neg(values[i], real)
    return out


@pytest.mark.parametrize("real, bound", [(np.float64, 1e-14), (np.float32, 2e-6)])
def test_exp_series_is_exact_on_its_range_in_each_precision(real, bound):
    sigma = np.linspace(0.0, rk.SIGMA_CAP, 200_001).astype(real)
    approx = _exp_neg_many(sigma, real)
    assert approx.dtype == real
    relative = np.abs(approx.astype(np.float64) / np.exp(-sigma.astype(np.float64)) - 1.0)
    assert relative.max() < bound
    assert rk.SIGMA_CAP > math.log(255.0)  # covers every sigma with alpha >= 1/255


@pytest.mark.parametrize("tile_size", [4, 8, 16])
def test_binning_lists_every_touching_pair_front_to_back(tile_size):
    """Brute force over the pixel centres: a pair whose alpha reaches 1/255 at a pixel of a tile is in
    that tile's list, and each list is in depth order."""
    scene, camera, pose = aerial_view(48, 36)
    view = CompiledRenderer({"tile_size": tile_size}).view(camera)
    proj = project(*(t.contiguous().numpy() for t in (scene.means, scene.quats, scene.scales, scene.opacities, scene.sh)),
                   pose[None].double().numpy(), view)
    arrays = [proj.means2d, proj.conics, proj.opacities, proj.depths, proj.extents, proj.pose_index]
    means2d, conics, opac, depths = (torch.from_numpy(a) for a in arrays[:4])
    tile_start, listed = bin_pairs(*arrays[:4], arrays[4], arrays[5], 1, view)
    tiles_x, _ = view.tiles
    ys, xs = np.meshgrid(np.arange(camera.height) + 0.5, np.arange(camera.width) + 0.5, indexing="ij")
    m, c, o = means2d.double().numpy(), conics.double().numpy(), opac.double().numpy()
    for i in range(len(o)):
        dx, dy = xs - m[i, 0], ys - m[i, 1]
        alpha = o[i] * np.exp(-(0.5 * (c[i, 0] * dx * dx + c[i, 2] * dy * dy) + c[i, 1] * dx * dy))
        rows, cols = np.nonzero(alpha >= 1.0 / 255.0)
        for tile in set((rows // tile_size * tiles_x + cols // tile_size).tolist()):
            assert i in listed[tile_start[tile] : tile_start[tile + 1]], (i, tile)
    d = depths.numpy()
    for tile in range(len(tile_start) - 1):
        assert np.all(np.diff(d[listed[tile_start[tile] : tile_start[tile + 1]]]) >= 0)


@pytest.mark.parametrize("num", [0, 1, 7, 5000])
def test_depth_order_is_numpys_stable_argsort(num):
    """The radix sort of the binning orders as ``np.argsort(kind="stable")``: ties by position, signed
    zeros equal, negatives and infinities in place."""
    depths = np.random.default_rng(num).uniform(0.5, 40.0, num)
    depths[::5] = depths[:1]  # ties
    if num > 6:
        depths[1:7] = [-3.0, 0.0, -0.0, np.inf, -np.inf, 2.0**-1074]
    assert np.array_equal(rk.depth_order(depths), np.argsort(depths, kind="stable"))
