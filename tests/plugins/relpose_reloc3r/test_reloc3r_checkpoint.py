"""Checkpoint loading in the three released forms, and clear errors for bad files."""

import pytest
import torch

from lsgsfw.io.errors import FormatError
from lsgsfw_plugins.relpose_reloc3r.checkpoint import CheckpointNotFoundError, load_network, save_network
from lsgsfw_plugins.relpose_reloc3r.network import Reloc3rArchitecture

from reloc3r_tiny import TINY, tiny_network

HEADS = Reloc3rArchitecture(enc_num_heads=TINY.enc_num_heads, dec_num_heads=TINY.dec_num_heads)


@pytest.mark.parametrize("form,name", [("wrapped", "Reloc3r-tiny.pth"), ("plain", "tiny_state.pth"), ("safetensors", "reloc3r-tiny")])
def test_round_trip_in_every_released_form(tmp_path, form, name):
    net = tiny_network(seed=3)
    path = save_network(net, tmp_path / name, form=form)
    loaded = load_network(path, HEADS)
    assert loaded.arch == net.arch
    original, restored = net.state_dict(), loaded.state_dict()
    assert original.keys() == restored.keys()
    assert all(torch.equal(original[k], restored[k]) for k in original)
    view1, view2 = torch.randn(1, 3, 224, 224), torch.randn(1, 3, 224, 224)
    with torch.no_grad():
        assert torch.allclose(net(view1, view2).pose2to1, loaded(view1, view2).pose2to1, atol=1e-6)


def test_safetensors_file_path_and_head_counts_from_config_json(tmp_path):
    folder = save_network(tiny_network(), tmp_path / "hf", form="safetensors")
    loaded = load_network(folder / "model.safetensors")  # default head counts (16/12) are overridden by config.json
    assert loaded.arch.enc_num_heads == TINY.enc_num_heads and loaded.arch.dec_num_heads == TINY.dec_num_heads


def test_ddp_prefix_and_extra_keys_are_accepted(tmp_path):
    state = {f"module.{k}": v for k, v in tiny_network().state_dict().items()}
    state["module.mask_token"] = torch.zeros(1)
    torch.save({"model": state, "optimizer": {}, "epoch": 3}, tmp_path / "ddp.pth")
    assert load_network(tmp_path / "ddp.pth", HEADS).arch == TINY


def test_missing_file_says_where_to_put_it(tmp_path):
    with pytest.raises(CheckpointNotFoundError) as info:
        load_network(tmp_path / "checkpoints" / "Reloc3r-512.pth")
    message = str(info.value)
    assert str(tmp_path / "checkpoints" / "Reloc3r-512.pth") in message
    assert "relpose.checkpoint=" in message and "siyan824/reloc3r-512" in message


def test_missing_parameter_names_file_and_key(tmp_path):
    state = tiny_network().state_dict()
    del state["dec_blocks.3.cross_attn.projk.weight"]
    torch.save(state, tmp_path / "broken.pth")
    with pytest.raises(FormatError, match=r"broken\.pth.*dec_blocks\.3\.cross_attn\.projk\.weight"):
        load_network(tmp_path / "broken.pth", HEADS)


def test_wrong_shape_names_the_key(tmp_path):
    state = tiny_network().state_dict()
    state["dec_norm.weight"] = torch.ones(5)
    torch.save(state, tmp_path / "shape.pth")
    with pytest.raises(FormatError, match=r"dec_norm\.weight.*\(5,\)"):
        load_network(tmp_path / "shape.pth", HEADS)


def test_not_a_checkpoint(tmp_path):
    (tmp_path / "junk.pth").write_bytes(b"definitely not a pickle")
    with pytest.raises(FormatError, match="junk.pth"):
        load_network(tmp_path / "junk.pth")
    torch.save({"patch_embed.proj.weight": torch.zeros(8, 3, 16, 16)}, tmp_path / "other.pth")
    with pytest.raises(FormatError, match="not a Reloc3r checkpoint"):
        load_network(tmp_path / "other.pth")
