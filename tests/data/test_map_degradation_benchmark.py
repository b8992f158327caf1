"""benchmarks/map_degradation_bias.py builds maps with one degradation each: each must change what it
names and nothing else, and "off" must give the ground truth (or the benchmark's table means nothing)."""

from __future__ import annotations

import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from map_degradation_bias import NO_DEGRADATION, degraded_maps  # noqa: E402

from lsgsfw.data.synthetic_uav.generate import plan_scenes  # noqa: E402
from lsgsfw.data.synthetic_uav.presets import preset_params  # noqa: E402


def test_each_map_carries_only_its_degradation():
    maps = degraded_maps("tiny", seed=0)
    truth = maps["ground truth"]
    off = plan_scenes(preset_params("tiny", seed=0, **NO_DEGRADATION)).degraded.scene
    assert torch.equal(off.means, truth.means) and torch.equal(off.sh, truth.sh) and torch.equal(off.opacities, truth.opacities)

    assert len(maps["missing Gaussians"]) < len(truth)
    assert len(maps["floaters"]) > len(truth)
    colour, position = maps["colour noise"], maps["position noise"]
    assert torch.equal(colour.means, truth.means) and not torch.equal(colour.sh, truth.sh)
    assert torch.equal(position.sh, truth.sh) and not torch.equal(position.means, truth.means)
    assert float((position.means - truth.means).abs().max()) < 0.2  # centimetres, not metres
    regions = maps["bad regions (blur, holes)"]
    assert len(regions) < len(truth) and float(regions.scales.max()) > float(truth.scales.max())  # holes, inflated splats
