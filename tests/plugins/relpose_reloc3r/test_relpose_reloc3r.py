"""The reloc3r component: contract suite (random weights: no accuracy checks), conventions, registry."""

import pytest
import torch
from omegaconf import OmegaConf

from lsgsfw.interfaces import RelPose
from lsgsfw.plugin import create_plugin_system
from lsgsfw.testing.contracts.relpose import RelPoseContractSuite, render_pair
from lsgsfw_plugins.relpose_reloc3r.checkpoint import CheckpointNotFoundError, save_network
from lsgsfw_plugins.relpose_reloc3r.config import Reloc3rRelPoseConfig
from lsgsfw_plugins.relpose_reloc3r.network import Reloc3rNet, Reloc3rOutput
from lsgsfw_plugins.relpose_reloc3r.relpose import SWAP_XY, Reloc3rRelPose

from reloc3r_tiny import TINY, tiny_network


def config(**overrides):
    return OmegaConf.structured(Reloc3rRelPoseConfig(enc_num_heads=TINY.enc_num_heads, dec_num_heads=TINY.dec_num_heads, **overrides))


class TestReloc3rRandomWeightsContract(RelPoseContractSuite):
    # Random weights cannot give the identity rotation for an identical pair or recover known
    # poses: the suite's accuracy checks are skipped; every interface promise is still checked.
    checks_accuracy = False

    @pytest.fixture
    def relpose(self, tiny_net):
        return Reloc3rRelPose(config(variant=224), tiny_net)


def test_forward_pass_at_512(tiny_net):
    pair = render_pair([0.0, 0.02, 0.0], [1.0, 0.0, 0.0])
    estimate = Reloc3rRelPose(config(variant=512), tiny_net).estimate(pair.query, pair.query_camera, pair.reference, pair.reference_camera)
    assert estimate.diagnostics["input_size_query"] == [512, 384]
    RelPoseContractSuite()._check_valid(estimate, pair)


class PlantedNet(Reloc3rNet):
    """A test double: the tiny network's poses, with a planted pose and cross-attention."""

    def __init__(self, pose2to1, target_token):
        super().__init__(TINY)
        self.pose2to1, self.target_token = pose2to1, target_token

    def forward(self, view1, view2, attention_layer=None):
        out = super().forward(view1, view2, attention_layer)
        attention = torch.full_like(out.cross_attention, 1e-4)
        attention[..., self.target_token] = 1.0
        inverse = torch.linalg.inv(self.pose2to1)[None]
        return Reloc3rOutput(inverse, self.pose2to1[None].float(), attention / attention.sum(-1, keepdim=True), out.grid1, out.grid2)


def test_pose2to1_is_converted_to_query_from_ref_and_the_match_to_pixels():
    R = torch.linalg.matrix_exp(torch.tensor([[0.0, -0.1, 0.05], [0.1, 0.0, -0.02], [-0.05, 0.02, 0.0]]))
    ref_from_query = torch.eye(4)
    ref_from_query[:3, :3], ref_from_query[:3, 3] = R, torch.tensor([0.0, 0.0, 2.0])
    net = PlantedNet(ref_from_query, target_token=5 * 14 + 9)  # 224 grid: row 5, column 9
    pair = render_pair([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])  # 320 x 240
    estimate = Reloc3rRelPose(config(variant=224, top_k=1), net).estimate(pair.query, pair.query_camera, pair.reference, pair.reference_camera)
    expected = torch.linalg.inv(ref_from_query.double())
    assert torch.allclose(estimate.query_from_ref[:3, :3], expected[:3, :3], atol=1e-6)
    assert torch.allclose(estimate.query_from_ref[:3, 3], expected[:3, 3] / expected[:3, 3].norm(), atol=1e-6)
    assert estimate.confidence == pytest.approx(1.0, abs=1e-3)  # the planted heads agree (float32 poses)
    # 320x240 -> 299x224, crop left 37: token (5, 9) centre (152, 88) in the input
    assert torch.allclose(estimate.ref_pixel, torch.tensor([(152 + 37) * 320 / 299, 88 * 240 / 224], dtype=torch.float64), atol=1e-9)


def test_portrait_pairs_run_transposed_and_convert_back(tiny_net):
    relpose = Reloc3rRelPose(config(variant=224), tiny_net)
    pair = render_pair([0.0, 0.02, 0.0], [1.0, 0.0, 0.0], size=(240, 320))  # portrait
    portrait = relpose.estimate(pair.query, pair.query_camera, pair.reference, pair.reference_camera)
    swapped_cam = pair.query_camera.resized(320, 240)  # only the size matters here
    landscape = relpose.estimate(pair.query.transpose(0, 1), swapped_cam, pair.reference.transpose(0, 1), swapped_cam)
    assert portrait.diagnostics["transposed"] and not landscape.diagnostics["transposed"]
    assert torch.allclose(portrait.query_from_ref[:3, :3], SWAP_XY @ landscape.query_from_ref[:3, :3] @ SWAP_XY, atol=1e-6)
    assert torch.allclose(portrait.ref_pixel, landscape.ref_pixel.flip(0), atol=1e-6)


def test_attention_layer_outside_the_decoder_is_refused(tiny_net):
    with pytest.raises(ValueError, match="attention_layer=6"):
        Reloc3rRelPose(config(attention_layer=6), tiny_net)


def test_registered_factory_loads_the_configured_checkpoint(tmp_path):
    system = create_plugin_system(store_in_hydra=False)
    assert system.registry.get("relpose", "reloc3r").schema is Reloc3rRelPoseConfig
    path = save_network(tiny_network(), tmp_path / "Reloc3r-tiny.pth")
    component = system.registry.create("relpose", config(checkpoint=str(path), variant=224))
    assert isinstance(component, RelPose)
    with pytest.raises(CheckpointNotFoundError, match="Reloc3r-512.pth"):
        system.registry.create("relpose", config(checkpoint=str(tmp_path / "Reloc3r-512.pth")))
