"""Preprocessing geometry and the cross-attention centre match (planted attention patterns)."""

import pytest
import torch

from lsgsfw_plugins.relpose_reloc3r.attention_match import border_weights, central_tokens, match_center, token_centers
from lsgsfw_plugins.relpose_reloc3r.preprocess import plan_transform, prepare_input


@pytest.mark.parametrize("size", [(320, 240), (1920, 1080), (500, 500), (240, 320), (333, 211)])
@pytest.mark.parametrize("variant", [224, 512])
def test_input_sizes_follow_the_variant(size, variant):
    tf = plan_transform(*size, variant)
    w, h = tf.input_size
    assert w % 16 == 0 and h % 16 == 0
    if variant == 224:
        assert (w, h) == (224, 224) and min(tf.resized_size) == 224
    else:
        assert max(tf.resized_size) == 512 and w <= tf.resized_size[0] and h <= tf.resized_size[1]
        if size[0] == size[1]:
            assert (w, h) == (512, 384)  # square images are cropped to 4:3, as the authors do


def test_pixel_mapping_round_trips_and_follows_the_image_content():
    tf = plan_transform(320, 240, 224)
    pixels = torch.tensor([[10.25, 7.5], [160.0, 120.0], [300.5, 200.0]], dtype=torch.float64)
    assert torch.allclose(tf.to_image(tf.to_input(pixels)), pixels, atol=1e-12)
    # a bright 8x8 block: its centre must land where to_input says
    image = torch.zeros(240, 320, 3)
    image[96:104, 200:208] = 1.0
    net_input = prepare_input(image, tf)[0, 0]  # [224, 224] in [-1, 1]
    weights = (net_input + 1).clamp_min(0)
    ys, xs = torch.meshgrid(torch.arange(224) + 0.5, torch.arange(224) + 0.5, indexing="ij")
    centroid = torch.tensor([(weights * xs).sum() / weights.sum(), (weights * ys).sum() / weights.sum()], dtype=torch.float64)
    assert torch.allclose(centroid, tf.to_input(torch.tensor([204.0, 100.0], dtype=torch.float64)), atol=0.05)


def test_input_is_normalised_to_minus_one_one():
    tf = plan_transform(64, 48, 512)
    x = prepare_input(torch.ones(48, 64, 3), tf)
    assert torch.allclose(x, torch.ones_like(x), atol=1e-5)
    x = prepare_input(torch.zeros(48, 64, 3), tf)
    assert torch.allclose(x, -torch.ones_like(x), atol=1e-5)


def test_token_centres_and_central_tokens():
    centers = token_centers((14, 14), 16)
    assert centers.shape == (196, 2)
    assert torch.equal(centers[14 * 3 + 9], torch.tensor([9.5 * 16, 3.5 * 16], dtype=torch.float64))
    center = central_tokens((24, 32), 16, 4)
    assert sorted(center.tolist()) == sorted([11 * 32 + 15, 11 * 32 + 16, 12 * 32 + 15, 12 * 32 + 16])
    assert border_weights((4, 5), 1, 0.0).reshape(4, 5)[1:3, 1:4].eq(1).all()
    assert border_weights((4, 5), 1, 0.0).sum() == 6


def planted(query_grid, ref_grid, targets, heads=3, background=1e-3):
    """Attention ``[heads, Nq, Nk]`` where every query token puts most mass on ``targets`` (token indices)."""
    n_q, n_k = query_grid[0] * query_grid[1], ref_grid[0] * ref_grid[1]
    attention = torch.full((heads, n_q, n_k), background)
    for token, weight in targets.items():
        attention[..., token] = weight
    return attention / attention.sum(-1, keepdim=True)


def test_planted_attention_gives_the_token_centre():
    ref_grid = (24, 32)
    target = 7 * 32 + 20  # row 7, column 20
    match = match_center(planted((14, 14), ref_grid, {target: 1.0}), (14, 14), ref_grid, 16, num_center_tokens=4, top_k=1)
    assert torch.allclose(match.ref_pixel, torch.tensor([20.5 * 16, 7.5 * 16], dtype=torch.float64))
    assert torch.allclose(match.query_pixel, torch.tensor([112.0, 112.0], dtype=torch.float64))  # centre of the 2x2 central tokens


def test_top_k_is_attention_weighted_and_border_tokens_are_dropped():
    ref_grid = (12, 16)
    a, b, border = 5 * 16 + 6, 5 * 16 + 8, 0 * 16 + 3  # two interior tokens and a stronger border token
    attention = planted((12, 16), ref_grid, {a: 0.3, b: 0.1, border: 0.5})
    match = match_center(attention, (12, 16), ref_grid, 16, top_k=2, border_weight=0.0)
    expected = (0.3 * torch.tensor([6.5, 5.5]) + 0.1 * torch.tensor([8.5, 5.5])) / 0.4 * 16
    assert torch.allclose(match.ref_pixel, expected.double(), atol=1e-9)
    kept = match_center(attention, (12, 16), ref_grid, 16, top_k=1, border_weight=1.0)
    assert torch.allclose(kept.ref_pixel, torch.tensor([3.5 * 16, 0.5 * 16], dtype=torch.float64))


def test_planted_match_maps_back_to_exact_image_pixels():
    ref_tf = plan_transform(1000, 750, 512)  # resized 512 x 384, no crop
    grid = (ref_tf.input_size[1] // 16, ref_tf.input_size[0] // 16)
    match = match_center(planted(grid, grid, {10 * grid[1] + 4: 1.0}), grid, grid, 16, top_k=1)
    pixel = ref_tf.to_image(match.ref_pixel)
    scale = 1000 / 512
    assert torch.allclose(pixel, torch.tensor([4.5 * 16 * scale, 10.5 * 16 * (750 / 384)], dtype=torch.float64), atol=1e-9)


def test_attention_shape_mismatch_is_refused():
    with pytest.raises(ValueError, match="does not fit"):
        match_center(torch.rand(2, 10, 10), (14, 14), (14, 14), 16)
