"""The map's Gaussians in memory along a Morton (Z-order) curve (``pipeline.map_order=morton``).

A renderer reads the Gaussians one view sees by index. In the order a trainer leaves them (SfM
points, then clones appended at every densification) those lie all over memory, and on a map larger
than the CPU's cache every read is a cache miss. Sorted along a Morton curve, Gaussians close in
space are close in memory: a 1M-Gaussian map's render with 48k in view then costs what a 100k map's
does (``benchmarks/render.py``, the map-size check). The order changes no Gaussian and, in the
renderers' front-to-back compositing by depth, no pixel; only sums over Gaussians (a pose gradient)
may round differently.
"""

from __future__ import annotations

import torch

from .types import GaussianScene

MAP_ORDERS = ("morton", "file")
BITS_PER_AXIS = 21  # 3 x 21 bits fit one int64 code

# (shift, mask) steps that move bit i of a 21-bit integer to bit 3 i
_SPREAD_STEPS = (
    (32, 0x1F00000000FFFF),
    (16, 0x1F0000FF0000FF),
    (8, 0x100F00F00F00F00F),
    (4, 0x10C30C30C30C30C3),
    (2, 0x1249249249249249),
)


def _spread_bits(values: torch.Tensor) -> torch.Tensor:
    """``values`` ``[N]`` int64 in [0, 2^21): bit i moved to bit 3 i (two zero bits between any two)."""
    values = values & ((1 << BITS_PER_AXIS) - 1)
    for shift, mask in _SPREAD_STEPS:
        values = (values | (values << shift)) & mask
    return values


def morton_codes(points: torch.Tensor) -> torch.Tensor:
    """``[N]`` int64 Morton codes of ``points`` ``[N, 3]``, quantised to 2^21 cells per axis over their
    bounding box (x in the lowest bit of each triple). Non-finite coordinates get the largest code."""
    points = points.detach().to(torch.float64)
    finite = torch.isfinite(points).all(-1)
    if not bool(finite.any()):
        return torch.zeros(points.shape[0], dtype=torch.int64, device=points.device)
    low = points[finite].min(0).values
    span = (points[finite].max(0).values - low).clamp_min(1e-12)
    cells = ((points - low) / span * ((1 << BITS_PER_AXIS) - 1)).nan_to_num(0.0).clamp(0, (1 << BITS_PER_AXIS) - 1).long()
    codes = _spread_bits(cells[:, 0]) | (_spread_bits(cells[:, 1]) << 1) | (_spread_bits(cells[:, 2]) << 2)
    return torch.where(finite, codes, torch.full_like(codes, torch.iinfo(torch.int64).max))


def spatially_ordered(scene: GaussianScene) -> GaussianScene:
    """``scene`` with its Gaussians sorted by the Morton code of their means (a copy; ties keep the
    file's order)."""
    order = torch.sort(morton_codes(scene.means), stable=True).indices
    return scene.subset(order.to(scene.means.device))


def map_in_order(scene: GaussianScene, order: str) -> GaussianScene:
    """The map as ``pipeline.map_order`` says: ``morton`` (:func:`spatially_ordered`) or ``file`` (as read)."""
    if order == "morton":
        return spatially_ordered(scene)
    if order == "file":
        return scene
    raise ValueError(f"pipeline.map_order must be one of {MAP_ORDERS}, got {order!r}")
