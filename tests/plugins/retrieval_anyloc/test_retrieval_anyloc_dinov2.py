"""DINOv2 ViT: official key names and shapes, checkpoint round trip, value-facet features."""

import pytest
import torch

from lsgsfw_plugins.retrieval_anyloc.dinov2_backbone import DinoV2Backbone, extract_facet, load_dinov2_checkpoint
from lsgsfw_plugins.retrieval_anyloc.dinov2_vit import build_dinov2
from lsgsfw_plugins.retrieval_anyloc.retriever import AnyLocRetriever

from anyloc_helpers import make_cfg


def random_vits(seed: int = 0):
    torch.manual_seed(seed)
    network = build_dinov2("vits")
    with torch.no_grad():
        for parameter in network.parameters():  # non-trivial values everywhere (ls gamma, tokens, ...)
            parameter.copy_(torch.randn_like(parameter) * 0.05 + (1.0 if parameter.ndim == 1 and parameter.numel() == 384 else 0.0))
    return network.eval()


@pytest.fixture(scope="module")
def vits_checkpoint(tmp_path_factory):
    path = tmp_path_factory.mktemp("weights") / "dinov2_vits14_pretrain.pth"
    torch.save(random_vits().state_dict(), path)
    return path


def test_official_key_names_and_shapes():
    state = build_dinov2("vits").state_dict()
    assert state["cls_token"].shape == (1, 1, 384)
    assert state["pos_embed"].shape == (1, 1370, 384)  # 1 + 37 * 37 (518 px)
    assert state["mask_token"].shape == (1, 384)
    assert state["patch_embed.proj.weight"].shape == (384, 3, 14, 14)
    assert state["blocks.11.attn.qkv.weight"].shape == (1152, 384)
    assert state["blocks.0.ls1.gamma"].shape == (384,)
    assert state["blocks.0.mlp.fc1.weight"].shape == (1536, 384)
    assert {"blocks.0.norm1.weight", "blocks.0.attn.proj.bias", "blocks.0.ls2.gamma", "norm.weight", "norm.bias"} <= set(state)
    assert not any("register" in key for key in state)  # the pretrain models have no registers
    with torch.device("meta"):  # ViT-G without allocating its 1.1B parameters
        giant = build_dinov2("vitg").state_dict()
    assert giant["blocks.39.mlp.w12.weight"].shape == (8192, 1536)  # SwiGLU hidden 4096
    assert giant["blocks.39.mlp.w3.weight"].shape == (1536, 4096)
    assert giant["pos_embed"].shape == (1, 1370, 1536)
    assert "blocks.40.norm1.weight" not in giant


def test_checkpoint_round_trip_is_strict_and_exact(vits_checkpoint):
    loaded = load_dinov2_checkpoint("vits", vits_checkpoint)
    original = random_vits()
    for key, tensor in original.state_dict().items():
        assert torch.equal(loaded.state_dict()[key], tensor), key
    images = torch.rand(1, 3, 56, 70)
    assert torch.allclose(loaded(images), original(images))


def test_missing_checkpoint_says_where_to_put_it(tmp_path):
    with pytest.raises(FileNotFoundError, match="dinov2_vitg14_pretrain.pth.*backbone.checkpoint"):
        load_dinov2_checkpoint("vitg", tmp_path / "dinov2_vitg14_pretrain.pth")
    with pytest.raises(FileNotFoundError, match="retriever.backbone.checkpoint"):
        load_dinov2_checkpoint("vitb", None)


def test_wrong_checkpoint_names_the_file_and_key(tmp_path, vits_checkpoint):
    state = torch.load(vits_checkpoint, weights_only=True)
    del state["blocks.3.ls1.gamma"]
    bad = tmp_path / "broken.pth"
    torch.save(state, bad)
    with pytest.raises(ValueError, match="broken.pth.*blocks.3.ls1.gamma"):
        load_dinov2_checkpoint("vits", bad)
    with pytest.raises(ValueError, match="dinov2_vits14_pretrain.pth.*'cls_token'.*vitb"):  # a ViT-S file as ViT-B
        load_dinov2_checkpoint("vitb", vits_checkpoint)
    state = torch.load(vits_checkpoint, weights_only=True)
    state["pos_embed"] = torch.zeros(1, 257, 384)  # a 16 x 16 grid instead of 37 x 37
    small_grid = tmp_path / "small_grid.pth"
    torch.save(state, small_grid)
    with pytest.raises(ValueError, match="small_grid.pth.*pos_embed"):
        load_dinov2_checkpoint("vits", small_grid)


def test_value_facet_is_the_third_of_qkv(vits_checkpoint):
    network = load_dinov2_checkpoint("vits", vits_checkpoint)
    images = torch.rand(1, 3, 42, 56)
    captured = {}
    handle = network.blocks[10].attn.qkv.register_forward_hook(lambda m, i, o: captured.setdefault("qkv", o))
    network(images)
    handle.remove()
    value = extract_facet(network, images, layer=10, facet="value")
    assert value.shape == (1, 3 * 4, 384)
    assert torch.allclose(value, captured["qkv"][:, 1:, 768:], atol=1e-5)


def test_pos_embed_interpolation():
    network = random_vits()
    assert network.interpolate_pos_encoding(37, 37) is network.pos_embed
    interpolated = network.interpolate_pos_encoding(5, 9)
    assert interpolated.shape == (1, 1 + 45, 384)
    assert torch.equal(interpolated[:, 0], network.pos_embed[:, 0])


@pytest.mark.parametrize("size", [(70, 98), (100, 131), (13, 20)], ids=["multiple_of_14", "not_multiple", "tiny"])
def test_backbone_features_of_any_size(vits_checkpoint, size):
    backbone = DinoV2Backbone("vits", vits_checkpoint, image_size=0)
    features = backbone.describe(torch.rand(*size, 3))
    grid = (max(size[0], 14) // 14) * (max(size[1], 14) // 14)  # cropped to multiples of 14
    assert features.shape == (grid, 384)
    assert torch.allclose(features.norm(dim=-1), torch.ones(grid), atol=1e-5)
    assert backbone.layer == 10 and backbone.settings()["facet"] == "value"


def test_retriever_with_dinov2_backbone(vits_checkpoint, tmp_path):
    from lsgsfw.testing import MockRenderer
    from anyloc_helpers import grid_database

    renderer = MockRenderer()
    database = grid_database(renderer, nx=2, ny=2)
    cfg = make_cfg(backbone={"name": "dinov2", "model": "vits", "checkpoint": str(vits_checkpoint)}, image_size=84,
                   num_clusters=4, db_augmentation=False)
    retriever = AnyLocRetriever(cfg)
    retriever.build(database, cache_dir=tmp_path)
    hits = retriever.retrieve(torch.rand(90, 125, 3))  # not a multiple of 14
    assert len(hits) == 3 and all(h.source == "real" for h in hits)
    assert retriever.vocabulary.shape == (4, 384)
