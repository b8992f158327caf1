"""Reliability masks: the paper's Laplacian patches and the authors' block variance."""

import pytest
import torch

from lsgsfw_plugins.refine_laplacian.masks import authors_variance_mask, laplacian_patch_mask


def half_textured_image(height=32, width=32, seed=0):
    """Left half random texture, right half flat grey."""
    g = torch.Generator().manual_seed(seed)
    image = torch.full((height, width, 3), 0.5)
    image[:, : width // 2] = torch.rand(height, width // 2, 3, generator=g)
    return image


def test_laplacian_mask_keeps_the_textured_patches():
    image = half_textured_image()
    valid = torch.ones(32, 32, dtype=torch.bool)
    mask, info = laplacian_patch_mask(image, valid, patch_size=8, tau=0.01, tau_mode="absolute")
    assert mask[:, :15].all()  # textured half
    assert not mask[:, 24:].any()  # flat half, away from the seam
    assert info["kept_patches"] == 8 and info["total_patches"] == 16


def test_laplacian_mask_quantile_keeps_the_requested_share():
    g = torch.Generator().manual_seed(1)
    image = torch.rand(64, 64, 3, generator=g) * torch.linspace(0, 1, 64)[None, :, None]  # texture grows to the right
    valid = torch.ones(64, 64, dtype=torch.bool)
    mask, info = laplacian_patch_mask(image, valid, patch_size=8, tau=0.75, tau_mode="quantile")
    assert info["kept_patches"] == 16  # a quarter of 64 patches
    assert mask[:, 56:].all() and not mask[:, :8].any()


def test_laplacian_mask_ignores_the_edge_of_the_map():
    """A flat map next to empty background must not be kept because of the edge."""
    image = torch.full((32, 32, 3), 0.6)
    image[:, 16:] = 0.0  # background
    valid = torch.zeros(32, 32, dtype=torch.bool)
    valid[:, :16] = True
    mask, info = laplacian_patch_mask(image, valid, patch_size=8, tau=1e-3, tau_mode="absolute")
    assert not mask.any()


def test_laplacian_mask_patch_sizes_that_do_not_divide_the_image():
    image = half_textured_image(30, 45)
    mask, info = laplacian_patch_mask(image, torch.ones(30, 45, dtype=torch.bool), patch_size=8, tau=0.5)
    assert mask.shape == (30, 45) and info["scores"].shape == (4, 6)


def test_laplacian_mask_rejects_bad_tau():
    image = half_textured_image()
    valid = torch.ones(32, 32, dtype=torch.bool)
    with pytest.raises(ValueError, match="tau"):
        laplacian_patch_mask(image, valid, 8, tau=2.0, tau_mode="quantile")
    with pytest.raises(ValueError, match="tau_mode"):
        laplacian_patch_mask(image, valid, 8, tau=0.5, tau_mode="median")


def test_authors_mask_is_dropped_when_half_of_the_blocks_pass():
    image = half_textured_image(40, 40)  # exactly half the 10x10 blocks are textured
    valid = torch.ones(40, 40, dtype=torch.bool)
    mask, info = authors_variance_mask(image, valid)
    assert info["passed_blocks"] == 50 and info["dropped"] and mask.all()


def test_authors_mask_keeps_the_passing_blocks_below_half():
    image = torch.full((40, 40, 3), 0.5)
    image[:8, :8] = torch.rand(8, 8, 3, generator=torch.Generator().manual_seed(0))  # 4 of 100 blocks
    mask, info = authors_variance_mask(image, torch.ones(40, 40, dtype=torch.bool))
    assert info["passed_blocks"] == 4 and not info["dropped"]
    assert mask[:8, :8].all() and mask.sum() == 64


def test_authors_mask_without_any_passing_block_uses_the_full_image():
    image = torch.full((40, 40, 3), 0.5)
    mask, info = authors_variance_mask(image, torch.ones(40, 40, dtype=torch.bool))
    assert info["passed_blocks"] == 0 and info["dropped"] and mask.all()
