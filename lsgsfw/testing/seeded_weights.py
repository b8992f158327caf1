"""Seeded random weights by parameter name, for checking a port against its reference code.

Two implementations of one network (the official code and a port) get the same weights when
both are filled from :func:`seeded_state_dict` over the same names and shapes: values are drawn
in sorted-name order from one seeded generator, so neither model's own initialisation (nor its
module order) matters, and a test can regenerate the weights from the seed instead of storing
them. :func:`state_dict_fingerprint` detects a change of torch's generator, which would make a
stored reference output meaningless.

Scales keep activations of a deep random network in a sane range and make every tensor matter:
matrices ``N(0, 1) / sqrt(fan_in)``; 1-D weights and layer scales (``*.weight``, ``*.gamma``)
``1 + 0.2 N(0, 1)``; biases ``0.1 N(0, 1)``; anything else (tokens, position tables)
``0.5 N(0, 1)``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import torch


def _scaled(name: str, values: torch.Tensor) -> torch.Tensor:
    """``values`` ``N(0, 1)`` of parameter ``name`` scaled as the module doc says."""
    if name.endswith(".bias"):
        return 0.1 * values
    if values.ndim >= 2 and name.endswith(".weight"):
        fan_in = values.numel() // values.shape[0]
        return values / math.sqrt(fan_in)
    if values.ndim == 1 and name.endswith((".weight", ".gamma")):
        return 1.0 + 0.2 * values
    return 0.5 * values


def seeded_state_dict(shapes: Mapping[str, Sequence[int]], seed: int) -> dict[str, torch.Tensor]:
    """float32 tensors for every ``name -> shape``, drawn in sorted-name order from ``seed``."""
    generator = torch.Generator().manual_seed(seed)
    return {
        name: _scaled(name, torch.randn(tuple(shapes[name]), generator=generator, dtype=torch.float32))
        for name in sorted(shapes)
    }


def state_dict_fingerprint(state: Mapping[str, torch.Tensor]) -> float:
    """Sum over sorted names of ``mean |w| * (index + 1)``: changes when any tensor's values or the names do."""
    return float(sum((index + 1) * state[name].double().abs().mean() for index, name in enumerate(sorted(state))))
