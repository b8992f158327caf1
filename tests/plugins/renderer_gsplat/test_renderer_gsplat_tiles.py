"""The vectorised tile intersection against gsplat's own (Python-loop) ``_isect_tiles``."""

from __future__ import annotations

import math

import pytest
import torch

from lsgsfw.testing import ground_grid_scene, nadir_pose, random_scene, tiny_camera
from gsplat_test_support import requires_gsplat

pytestmark = requires_gsplat


def projected(scene, camera, poses, tile_size):
    from gsplat.cuda._torch_impl import _fully_fused_projection, _quat_scale_to_covar_preci

    covars, _ = _quat_scale_to_covar_preci(scene.quats, scene.scales, True, False)
    Ks = camera.K.to(scene.dtype).expand(poses.shape[0], 3, 3)
    radii, means2d, depths, _, _ = _fully_fused_projection(scene.means, covars, poses.to(scene.dtype), Ks, camera.width, camera.height)
    return means2d, radii, depths, tile_size, math.ceil(camera.width / tile_size), math.ceil(camera.height / tile_size)


@pytest.mark.parametrize("tile_size", [4, 16])
def test_same_intersections_and_order_as_gsplat(tile_size):
    from gsplat.cuda._torch_impl import _isect_tiles
    from lsgsfw_plugins.renderer_gsplat.tiles import isect_tiles

    scene = random_scene(80, seed=3, extent=1.0)
    poses = torch.stack([nadir_pose(2.5), nadir_pose(3.0, x=0.4)])  # two images: the image bits of the key
    args = projected(scene, tiny_camera(37, 29, fov_deg=70), poses, tile_size)
    ours = isect_tiles(*args)
    theirs = _isect_tiles(*args, sort=True)
    assert ours[1].numel() > 50
    for a, b in zip(ours, theirs):  # random depths: no ties, so the sorted order is unique
        assert a.dtype == b.dtype and torch.equal(a, b)


def test_equal_depths_keep_the_gaussian_order():
    """A plane seen from nadir: every depth is equal, so the order is the Gaussians' (as CUDA's stable radix sort)."""
    from lsgsfw_plugins.renderer_gsplat.tiles import isect_tiles

    scene = ground_grid_scene(size=12, spacing=0.25)
    _, isect_ids, flatten_ids = isect_tiles(*projected(scene, tiny_camera(40, 30), nadir_pose(3.0)[None], 16))
    tiles = isect_ids >> 32
    for tile in tiles.unique():
        ids = flatten_ids[tiles == tile]
        assert torch.equal(ids, ids.sort().values)
