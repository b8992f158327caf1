"""plan_transform's network-input sizes against the official loader's (fixtures/reloc3r_input_sizes.json).

The sizes were produced by the official ``reloc3r.utils.image.load_images`` on 40 image sizes
(named and random, landscape, portrait, square, up- and downscaled) for both variants;
``benchmarks/port_check/reloc3r_preprocess.py`` also checks there that the crop offsets agree.
"""

import json
from pathlib import Path

import pytest

from lsgsfw_plugins.relpose_reloc3r.preprocess import plan_transform

CASES = json.loads((Path(__file__).parent / "fixtures" / "reloc3r_input_sizes.json").read_text())["cases"]


def test_fixture_covers_both_variants_and_orientations():
    assert {case["variant"] for case in CASES} == {224, 512}
    assert any(w > h for w, h in (case["image_size"] for case in CASES))
    assert any(w < h for w, h in (case["image_size"] for case in CASES))
    assert any(w == h for w, h in (case["image_size"] for case in CASES))


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"{c['image_size'][0]}x{c['image_size'][1]}-{c['variant']}")
def test_input_size_is_the_official_one(case):
    width, height = case["image_size"]
    assert list(plan_transform(width, height, case["variant"]).input_size) == case["official_input_size"]
