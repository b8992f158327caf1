"""Chunk-wise culling of large static maps: the cost of a render follows the visible part of the
map, not its size.

The Gaussians are put in Morton (Z-curve) order of their centres and cut into chunks of
consecutive Gaussians, each bounded by a sphere (centre, radius) and the largest 3D reach of its
members. A render tests the chunks first (conservatively: a chunk that fails cannot hold a
Gaussian that passes :func:`~.projection.cull`) and runs the per-Gaussian test on the members of
the chunks that pass, in ascending index order, so the result is exactly that of culling all.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from .projection import Intrinsics, camera_rows, max_reach, screen_reach_bounds, within_screen_band
from .sorting import argsort_distinct, sort_distinct

MORTON_BITS = 10  # per axis: a 1024^3 grid over the map's bounding box


@dataclass
class CullIndex:
    """Chunks of a map.

    Attributes:
        members: ``[C, chunk_size]`` Gaussian indices of each chunk (``N`` pads the last chunk).
        centres: ``[C, 3]`` chunk bounding-sphere centres (world).
        radius: ``[C]`` largest distance of a member's centre from the chunk centre.
        reach: ``[C]`` largest 3D reach of a member (3.33 x its largest scale).
        unbounded: ``[C]`` chunks with a non-finite member: always tested member by member.
        num_gaussians: ``N``.
    """

    members: torch.Tensor
    centres: torch.Tensor
    radius: torch.Tensor
    reach: torch.Tensor
    unbounded: torch.Tensor
    num_gaussians: int


def _spread_bits(v: torch.Tensor) -> torch.Tensor:
    """The 10 low bits of ``v`` (int64) moved to every third bit position (Morton interleaving)."""
    v = (v | (v << 16)) & 0x030000FF
    v = (v | (v << 8)) & 0x0300F00F
    v = (v | (v << 4)) & 0x030C30C3
    return (v | (v << 2)) & 0x09249249


def morton_order(points: torch.Tensor) -> torch.Tensor:
    """``[N]`` permutation putting ``points [N, 3]`` in Z-curve order (ties by index)."""
    lo, hi = points.amin(0), points.amax(0)
    cells = (points - lo) / (hi - lo).clamp_min(1e-12) * (2**MORTON_BITS - 1)
    q = cells.round().long().clamp_(0, 2**MORTON_BITS - 1)
    code = _spread_bits(q[:, 0]) | (_spread_bits(q[:, 1]) << 1) | (_spread_bits(q[:, 2]) << 2)
    n = points.shape[0]
    return argsort_distinct(code * n + torch.arange(n, device=points.device))  # code < 2^30: no overflow below 2^33 points


@torch.no_grad()
def build_cull_index(means: torch.Tensor, scales: torch.Tensor, chunk_size: int) -> CullIndex:
    """Chunks of ``chunk_size`` Morton-consecutive Gaussians (``means, scales [N, 3]``)."""
    n = means.shape[0]
    order = morton_order(means)
    num_chunks = max(1, math.ceil(n / chunk_size))
    members = torch.full((num_chunks * chunk_size,), n, dtype=torch.long, device=means.device)
    members[:n] = order
    members = members.reshape(num_chunks, chunk_size)
    # padding slots repeat their chunk's first member, so that they change no bound
    geometry = torch.where(members < n, members, members[:, :1])
    points = means[geometry]  # [C, chunk, 3]
    centres = 0.5 * (points.amin(1) + points.amax(1))
    radius = (points - centres[:, None]).norm(dim=-1).amax(1)
    reach = max_reach(scales)[geometry].amax(1)
    unbounded = ~(torch.isfinite(radius) & torch.isfinite(reach) & torch.isfinite(centres).all(-1))
    return CullIndex(members, centres, radius, reach, unbounded, n)


@torch.no_grad()
def candidate_gaussians(
    index: CullIndex, cam_from_world: torch.Tensor, intr: Intrinsics, near: float, far: float, eps2d: float
) -> torch.Tensor:
    """``[K]`` ascending indices of the Gaussians in chunks that some pose ``[B, 4, 4]`` may see.

    :func:`~.projection.cull` keeps a Gaussian at camera point ``p`` (reach ``r``) when
    ``near < z < far`` and ``f(p) = |fx x + (cx - W/2) z| - (W/2 + slack) z < gain r`` (and the same
    in y). ``z`` moves by at most ``|dp|`` and ``f`` by at most ``L |dp|`` with
    ``L = sqrt(fx^2 + (cx - W/2)^2) + W/2 + slack``, so a chunk of radius ``rho`` and largest reach
    ``R`` can hold such a Gaussian only if its centre passes the test with ``gain R + L rho``
    and the depth range widened by ``rho``.
    """
    x, y, z = camera_rows(index.centres, cam_from_world)  # [B, C]
    gain_x, gain_y, slack = screen_reach_bounds(intr, eps2d)
    rho, reach = index.radius[None], index.reach[None]
    ok = (z - rho < far) & (z + rho > near)
    for u, focal, principal, size, gain in ((x, intr.fx, intr.cx, intr.width, gain_x), (y, intr.fy, intr.cy, intr.height, gain_y)):
        lipschitz = math.hypot(focal, principal - 0.5 * size) + 0.5 * size + slack
        ok &= within_screen_band(u, z, focal, principal, size, slack, gain * reach + lipschitz * rho)
    members = index.members[ok.any(0) | index.unbounded].reshape(-1)
    return sort_distinct(members[members < index.num_gaussians])
