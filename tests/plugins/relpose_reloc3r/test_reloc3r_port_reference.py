"""Our Reloc3r port against stored outputs of the official code (fixtures/reloc3r_reference.*).

The weights are regenerated from the stored seed over the official parameter names, written as
the official Hub checkpoint and loaded through the plugin's checkpoint code; rotation,
translation direction, the decoder cross-attention of the query's tokens and the centre match
must agree with the official outputs to 1e-4. Regenerate with
``benchmarks/port_check/reloc3r_port.py --write-fixture`` (docs/port_check.md).
"""

import numpy as np
import pytest

from lsgsfw.testing.seeded_weights import seeded_state_dict, state_dict_fingerprint
from lsgsfw_plugins.relpose_reloc3r.checkpoint import load_network
from lsgsfw_plugins.relpose_reloc3r.network import expected_state_dict_shapes

import reloc3r_reference_case as case


@pytest.fixture(scope="module")
def stored():
    return case.load_fixture()


@pytest.fixture(scope="module")
def port_net(stored, tmp_path_factory):
    _, _, meta = stored
    shapes = {name: tuple(shape) for name, shape in meta["parameter_shapes"].items()}
    state = seeded_state_dict(shapes, meta["weight_seed"])
    assert state_dict_fingerprint(state) == pytest.approx(meta["weights_fingerprint"], rel=1e-9), (
        "seeded weights differ from those the fixture was made with (torch's generator changed?): regenerate the fixture"
    )
    folder = case.write_hub_checkpoint(state, tmp_path_factory.mktemp("reloc3r") / "hub", meta["official_config"])
    return load_network(folder)


def test_case_is_the_one_the_fixture_was_made_from(stored):
    images, _, meta = stored
    assert meta["official_config"] == case.official_config()
    assert meta["attention_layer"] == case.ATTENTION_LAYER
    assert [tuple(pair) for pair in meta["pairs"]] == list(case.PAIRS)
    assert all(np.array_equal(a, b) for a, b in zip(images, case.seeded_images(meta["image_seed"]), strict=True))


def test_port_parameter_names_and_shapes_are_the_official_ones(stored):
    _, _, meta = stored
    official = {name: tuple(shape) for name, shape in meta["parameter_shapes"].items()}
    assert expected_state_dict_shapes(case.ARCH) == official


def test_port_agrees_with_the_official_outputs(stored, port_net):
    images, reference, _ = stored
    worst = case.max_differences(reference, case.port_outputs(port_net, images))
    assert set(worst) == {
        "pose1to2_rotation", "pose1to2_translation_direction", "pose2to1_rotation",
        "pose2to1_translation_direction", "attention", "match_ref_pixel",
    }
    assert all(value <= case.TOLERANCE for value in worst.values()), worst


def test_comparison_detects_a_one_percent_rope_frequency_change(stored, tmp_path):
    images, reference, meta = stored
    shapes = {name: tuple(shape) for name, shape in meta["parameter_shapes"].items()}
    config = dict(meta["official_config"], pos_embed="RoPE101")  # read by load_network from config.json
    net = load_network(case.write_hub_checkpoint(seeded_state_dict(shapes, meta["weight_seed"]), tmp_path / "hub", config))
    worst = case.max_differences(reference, case.port_outputs(net, images))
    assert worst["attention"] > case.TOLERANCE and worst["pose2to1_rotation"] > case.TOLERANCE
