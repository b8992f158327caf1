"""Dense RootSIFT: shapes, norms, orientation bins, flat-window filtering."""

import torch

from lsgsfw_plugins.retrieval_anyloc.dense_sift import DenseSiftBackbone, dense_rootsift, orientation_histograms, triangle_filter


def test_descriptors_are_unit_rootsift():
    backbone = DenseSiftBackbone(image_size=160, bin_sizes=[4, 6], stride=4)
    descriptors = backbone.describe(torch.rand(120, 160, 3, generator=torch.Generator().manual_seed(0)))
    assert descriptors.ndim == 2 and descriptors.shape[1] == 128 and len(descriptors) > 1000
    assert torch.allclose(descriptors.norm(dim=1), torch.ones(len(descriptors)), atol=1e-5)
    assert float(descriptors.min()) >= 0.0  # square roots of an L1-normalised histogram


def test_grid_size():
    gray = torch.rand(1, 1, 64, 80)
    descriptors, contrast = dense_rootsift(gray, bin_size=4, stride=4)
    # cell centres span 3 * 4 = 12 px, the window starts at the border: (64 - 16) / 4 + 1 rows
    assert descriptors.shape == (13 * 17, 128) and contrast.shape == (13 * 17,)


def test_orientation_of_a_horizontal_ramp():
    ramp = torch.linspace(0, 1, 40).repeat(30, 1)[None, None]  # intensity grows with x: gradient angle 0
    histograms = orientation_histograms(ramp)
    assert torch.allclose(histograms[0, 0, 5:-5, 5:-5], torch.full((20, 30), 1 / 39), atol=1e-6)
    assert float(histograms[0, 1:, 5:-5, 5:-5].abs().max()) < 1e-6


def test_triangle_filter_weights():
    impulse = torch.zeros(1, 1, 9, 9)
    impulse[0, 0, 4, 4] = 1.0
    response = triangle_filter(impulse, 3)[0, 0]
    assert float(response[4, 4]) == 1.0
    assert abs(float(response[4, 5]) - 2 / 3) < 1e-6 and abs(float(response[3, 5]) - 4 / 9) < 1e-6
    assert float(response[4, 7]) == 0.0


def test_flat_image_still_has_descriptors_and_flat_windows_are_dropped():
    backbone = DenseSiftBackbone(image_size=96)
    assert len(backbone.describe(torch.full((72, 96, 3), 0.3))) > 0
    half = torch.full((72, 96, 3), 0.3)
    half[:, :48] = torch.rand(72, 48, 3, generator=torch.Generator().manual_seed(0))
    textured = torch.rand(72, 96, 3, generator=torch.Generator().manual_seed(0))
    assert len(backbone.describe(half)) < 0.75 * len(backbone.describe(textured))


def test_settings_key_the_cache():
    a = DenseSiftBackbone(image_size=320, stride=4).settings()
    assert a != DenseSiftBackbone(image_size=320, stride=5).settings()
    assert a != DenseSiftBackbone(image_size=240, stride=4).settings()
