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
from lsgsfw_plugins.retrieval_anyloc.dinov2_backbone import crop_to_patch_multiple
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


# torchvision CenterCrop's top offset (AnyLoc crops with it) for every excess over a multiple of 14:
# int(round(excess / 2)), Python's round-half-to-even
CENTER_CROP_OFFSET = {0: 0, 1: 0, 2: 1, 3: 2, 4: 2, 5: 2, 6: 3, 7: 4, 8: 4, 9: 4, 10: 5, 11: 6, 12: 6, 13: 6}


@pytest.mark.parametrize("excess", sorted(CENTER_CROP_OFFSET))
def test_crop_to_patch_multiple_starts_where_anylocs_center_crop_does(excess):
    rows, cols = 28 + excess, 42 + (13 - excess)
    grid = torch.arange(rows, dtype=torch.float32)[:, None] * 1000 + torch.arange(cols, dtype=torch.float32)  # value = 1000 row + col
    cropped = crop_to_patch_multiple(grid.expand(1, 3, rows, cols))
    assert cropped.shape[-2:] == (28, 42)
    assert cropped[0, 0, 0, 0] == 1000 * CENTER_CROP_OFFSET[excess] + CENTER_CROP_OFFSET[13 - excess]
