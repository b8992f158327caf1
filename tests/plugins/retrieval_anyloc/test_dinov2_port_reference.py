"""Our DINOv2 port against stored outputs of the official code (fixtures/dinov2_reference.*).

The weights are regenerated from the stored seeds over the official parameter names (ViT-S/14
through the checkpoint loader, and a small SwiGLU ViT); the AnyLoc value facet of the chosen
block, the backbone's descriptors and the final CLS / patch tokens must agree with the official
outputs to 1e-4. Regenerate with ``benchmarks/port_check/dinov2_port.py --write-fixture``
(docs/port_check.md).
"""

import numpy as np
import pytest
import torch

from lsgsfw.testing.seeded_weights import seeded_state_dict, state_dict_fingerprint
from lsgsfw_plugins.retrieval_anyloc.dinov2_vit import DinoVisionTransformer, build_dinov2

import dinov2_reference_case as case


@pytest.fixture(scope="module")
def stored():
    return case.load_fixture()


def official_state(meta: dict, name: str) -> dict[str, torch.Tensor]:
    entry = meta["cases"][name]
    state = seeded_state_dict({key: tuple(shape) for key, shape in entry["parameter_shapes"].items()}, entry["weight_seed"])
    assert state_dict_fingerprint(state) == pytest.approx(entry["weights_fingerprint"], rel=1e-9), (
        "seeded weights differ from those the fixture was made with (torch's generator changed?): regenerate the fixture"
    )
    return state


def test_case_is_the_one_the_fixture_was_made_from(stored):
    images, _, meta = stored
    assert {name: entry["layer"] for name, entry in meta["cases"].items()} == case.LAYERS
    assert all(np.array_equal(a, b) for a, b in zip(images, case.seeded_images(meta["image_seed"]), strict=True))


@pytest.mark.parametrize("name", case.CASES)
def test_port_parameter_names_and_shapes_are_the_official_ones(stored, name):
    _, _, meta = stored
    official = {key: tuple(shape) for key, shape in meta["cases"][name]["parameter_shapes"].items()}
    with torch.device("meta"):
        network = build_dinov2("vits") if name == "vits" else DinoVisionTransformer(case.SWIGLU_ARCH)
    assert {key: tuple(t.shape) for key, t in network.state_dict().items()} == official


@pytest.mark.parametrize("name", case.CASES)
def test_port_agrees_with_the_official_outputs(stored, name, tmp_path):
    images, reference, meta = stored
    backbone = case.build_port(name, official_state(meta, name), tmp_path)
    worst = case.max_differences(reference[name], case.port_outputs(name, backbone, images))
    assert {"value_rows", "value_mean", "cls_token", "patch_tokens_rows", "patch_tokens_mean"} <= set(worst)
    assert all(value <= case.TOLERANCE for value in worst.values()), worst


def test_comparison_detects_position_interpolation_without_the_offset(stored, tmp_path, monkeypatch):
    images, reference, meta = stored
    monkeypatch.setattr(DinoVisionTransformer, "interpolate_offset", 0.0)
    backbone = case.build_port("swiglu", official_state(meta, "swiglu"), tmp_path)
    worst = case.max_differences(reference["swiglu"], case.port_outputs("swiglu", backbone, images))
    assert worst["value_rows"] > case.TOLERANCE and worst["cls_token"] > case.TOLERANCE
