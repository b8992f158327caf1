"""Reloc3r network: released key layout (full size on the meta device), attention maps, RoPE, SVD head."""

import pytest
import torch

from lsgsfw_plugins.relpose_reloc3r.network import Reloc3rArchitecture, Reloc3rNet, RoPE2D, expected_state_dict_shapes, svd_rotation

from reloc3r_tiny import TINY


def released_layout() -> dict[str, tuple[int, ...]]:
    """The key layout of the released Reloc3r checkpoints, written out from the CroCo/Reloc3r names."""
    enc, dec, head = 1024, 768, 1024
    layout = {"patch_embed.proj.weight": (enc, 3, 16, 16), "patch_embed.proj.bias": (enc,)}

    def linear(prefix, out_dim, in_dim):
        layout[f"{prefix}.weight"] = (out_dim, in_dim)
        layout[f"{prefix}.bias"] = (out_dim,)

    def norm(prefix, dim):
        layout[f"{prefix}.weight"] = (dim,)
        layout[f"{prefix}.bias"] = (dim,)

    for i in range(24):
        p = f"enc_blocks.{i}"
        norm(f"{p}.norm1", enc); linear(f"{p}.attn.qkv", 3 * enc, enc); linear(f"{p}.attn.proj", enc, enc)
        norm(f"{p}.norm2", enc); linear(f"{p}.mlp.fc1", 4 * enc, enc); linear(f"{p}.mlp.fc2", enc, 4 * enc)
    norm("enc_norm", enc)
    linear("decoder_embed", dec, enc)
    for i in range(12):
        p = f"dec_blocks.{i}"
        norm(f"{p}.norm1", dec); linear(f"{p}.attn.qkv", 3 * dec, dec); linear(f"{p}.attn.proj", dec, dec)
        for name in ("projq", "projk", "projv", "proj"):
            linear(f"{p}.cross_attn.{name}", dec, dec)
        norm(f"{p}.norm2", dec); norm(f"{p}.norm3", dec); norm(f"{p}.norm_y", dec)
        linear(f"{p}.mlp.fc1", 4 * dec, dec); linear(f"{p}.mlp.fc2", dec, 4 * dec)
    norm("dec_norm", dec)
    linear("pose_head.proj", head, dec)
    for b in range(2):
        for c in (1, 2, 3):
            layout[f"pose_head.res_conv.{b}.res_conv{c}.weight"] = (head, head, 1, 1)
            layout[f"pose_head.res_conv.{b}.res_conv{c}.bias"] = (head,)
    linear("pose_head.more_mlps.0", head, head); linear("pose_head.more_mlps.2", head, head)
    linear("pose_head.fc_t", 3, head); linear("pose_head.fc_rot", 9, head)
    return layout


def test_full_size_state_dict_matches_the_released_layout_without_allocating():
    shapes = expected_state_dict_shapes(Reloc3rArchitecture())  # built on the meta device
    assert shapes == released_layout()
    assert sum(torch.Size(s).numel() for s in shapes.values()) > 400e6  # ViT-L encoder + ViT-B decoder + head


def test_full_size_model_lives_on_the_meta_device():
    with torch.device("meta"):
        net = Reloc3rNet(Reloc3rArchitecture())
    assert all(p.is_meta for p in net.parameters())


@pytest.mark.parametrize("size", [(224, 224), (384, 512)])
def test_forward_shapes_and_attention_maps(tiny_net, size):
    h, w = size
    view1, view2 = torch.randn(1, 3, h, w), torch.randn(1, 3, h, w)
    with torch.no_grad():
        out = tiny_net(view1, view2, attention_layer=5)
    n = (h // 16) * (w // 16)
    assert out.grid1 == out.grid2 == (h // 16, w // 16)
    assert out.pose1to2.shape == out.pose2to1.shape == (1, 4, 4)
    assert out.cross_attention.shape == (1, TINY.dec_num_heads, n, n)
    assert torch.allclose(out.cross_attention.sum(-1), torch.ones(1, TINY.dec_num_heads, n), atol=1e-5)
    R = out.pose2to1[0, :3, :3]
    assert torch.allclose(R @ R.T, torch.eye(3), atol=1e-5) and torch.det(R) > 0


def test_views_of_different_sizes(tiny_net):
    with torch.no_grad():
        out = tiny_net(torch.randn(1, 3, 224, 224), torch.randn(1, 3, 192, 256), attention_layer=0)
    assert out.grid1 == (14, 14) and out.grid2 == (12, 16)
    assert out.cross_attention.shape == (1, TINY.dec_num_heads, 12 * 16, 14 * 14)  # query (view2) tokens x reference tokens


def test_capturing_attention_does_not_change_the_poses(tiny_net):
    view1, view2 = torch.randn(1, 3, 224, 224), torch.randn(1, 3, 224, 224)
    with torch.no_grad():
        plain, captured = tiny_net(view1, view2), tiny_net(view1, view2, attention_layer=3)
    assert plain.cross_attention is None
    assert torch.allclose(plain.pose2to1, captured.pose2to1, atol=1e-5)


def test_input_not_a_multiple_of_the_patch_size_is_refused(tiny_net):
    with pytest.raises(ValueError, match="multiple of the patch size"):
        tiny_net(torch.randn(1, 3, 200, 224), torch.randn(1, 3, 200, 224))


def test_rope_scores_depend_only_on_relative_positions():
    rope = RoPE2D(100.0)
    q, k = torch.randn(1, 1, 1, 8, dtype=torch.float64), torch.randn(1, 1, 1, 8, dtype=torch.float64)

    def score(pq, pk):
        return float((rope(q, torch.tensor([[pq]])) * rope(k, torch.tensor([[pk]]))).sum())

    assert score((2, 3), (5, 1)) == pytest.approx(score((7, 10), (10, 8)), abs=1e-5)  # float32 angle tables
    assert score((2, 3), (5, 1)) != pytest.approx(score((2, 3), (5, 2)), abs=1e-3)


def test_svd_head_returns_the_nearest_rotation():
    R = torch.linalg.matrix_exp(torch.tensor([[0.0, -0.3, 0.2], [0.3, 0.0, -0.1], [-0.2, 0.1, 0.0]]))
    assert torch.allclose(svd_rotation((2.5 * R).reshape(1, 9))[0], R, atol=1e-5)
    out = svd_rotation(torch.randn(16, 9))
    assert torch.allclose(out @ out.transpose(1, 2), torch.eye(3).expand(16, 3, 3), atol=1e-5)
    assert torch.allclose(torch.det(out), torch.ones(16), atol=1e-5)
