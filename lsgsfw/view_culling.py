"""Which Gaussians of a map can reach a view at all: a conservative test, for work on a map's seen part.

A Gaussian's alpha is below the 1/255 cut-off (DESIGN.md) farther than ``sqrt(2 ln 255)`` ~ 3.33
standard deviations from its centre, whatever its opacity; inside the sphere of radius
:data:`REACH_SIGMAS` times its largest scale lies everything it can draw. Where that sphere lies
wholly outside the view's frustum, widened by a margin of pixels for the renderer's screen-space blur
(``eps2d``) and its pixel-centre rounding, the Gaussian touches no pixel of that view. The test may
keep a Gaussian that does not render (near the frustum's corners, or culled by a renderer's near plane)
but never drops one that does, so renders of the kept part equal renders of the whole map.
"""

from __future__ import annotations

from typing import Sequence

import torch

from .types import Camera, GaussianScene

REACH_SIGMAS = 3.5  # > sqrt(2 ln 255) = 3.33: the alpha >= 1/255 ellipsoid of any opacity lies inside
MARGIN_PX = 4.0  # the frustum widened by this many pixels on each side (eps2d 0.3 px^2 adds < 2 px at 3.33 sigma)


def may_reach_view(scene: GaussianScene, camera: Camera, cam_from_world: torch.Tensor, margin_px: float = MARGIN_PX) -> torch.Tensor:
    """``[N]`` bool: False where the Gaussian cannot touch a pixel of ``camera`` at ``cam_from_world`` ``[4, 4]``.

    Each of the four side planes of the frustum (through the camera centre and an image edge moved
    out by ``margin_px``) and the camera's own plane bound the sphere: it is dropped where its centre
    lies farther than its radius outside any of them.
    """
    pose = cam_from_world.to(device=scene.means.device, dtype=torch.float64)
    points = scene.means.detach().double() @ pose[:3, :3].T + pose[:3, 3]  # [N, 3] camera axes
    radius = REACH_SIGMAS * scene.scales.detach().double().amax(-1)  # [N]
    x, y, z = points.unbind(-1)
    left, right = (-margin_px - camera.cx) / camera.fx, (camera.width + margin_px - camera.cx) / camera.fx
    top, bottom = (-margin_px - camera.cy) / camera.fy, (camera.height + margin_px - camera.cy) / camera.fy
    inside = z > -radius
    # signed distances to the planes x = slope z (positive inside): (x - slope z) / sqrt(1 + slope^2)
    for coordinate, slope, sign in ((x, left, 1.0), (x, right, -1.0), (y, top, 1.0), (y, bottom, -1.0)):
        inside &= sign * (coordinate - slope * z) / (1.0 + slope * slope) ** 0.5 > -radius
    return inside


def seen_part(scene: GaussianScene, views: Sequence[tuple[Camera, torch.Tensor]]) -> torch.Tensor:
    """``[M]`` int64 indices (ascending, so the map's order is kept) of the Gaussians that may reach
    at least one of ``views`` (camera, cam_from_world ``[4, 4]``)."""
    seen = torch.zeros(scene.means.shape[0], dtype=torch.bool, device=scene.means.device)
    for camera, cam_from_world in views:
        seen |= may_reach_view(scene, camera, cam_from_world)
    return torch.nonzero(seen).squeeze(1)


__all__ = ["may_reach_view", "seen_part", "REACH_SIGMAS", "MARGIN_PX"]
