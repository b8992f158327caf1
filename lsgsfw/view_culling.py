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

import numpy as np
import torch
from numba import njit

from .types import Camera, GaussianScene

REACH_SIGMAS = 3.5  # > sqrt(2 ln 255) = 3.33: the alpha >= 1/255 ellipsoid of any opacity lies inside
# the frustum widened by this many pixels on each side: a screen-space blur of eps2d px^2 reaches sqrt(eps2d) 3.33 px
# beyond a Gaussian's own footprint, 1.8 px at the renderers' default 0.3; the margin covers eps2d up to 1.4 px^2
MARGIN_PX = 4.0


def _edge_slopes(camera: Camera, margin_px: float) -> tuple[float, float, float, float]:
    """(left, right, top, bottom): x / z and y / z of the image's edges moved out by ``margin_px``."""
    return ((-margin_px - camera.cx) / camera.fx, (camera.width + margin_px - camera.cx) / camera.fx,
            (-margin_px - camera.cy) / camera.fy, (camera.height + margin_px - camera.cy) / camera.fy)


def frustum_normals(camera: Camera, margin_px: float, dtype: torch.dtype = torch.float64) -> torch.Tensor:
    """``[5, 3]`` inward unit normals (camera axes) of the planes through the camera centre and each
    image edge moved out by ``margin_px`` (x = slope z, y = slope z), and of the plane z = 0."""
    left, right, top, bottom = _edge_slopes(camera, margin_px)
    normals = torch.tensor([[1.0, 0.0, -left], [-1.0, 0.0, right], [0.0, 1.0, -top], [0.0, -1.0, bottom], [0.0, 0.0, 1.0]], dtype=dtype)
    return normals / normals.norm(dim=1, keepdim=True)


def frustum_corners(camera: Camera, margin_px: float) -> torch.Tensor:
    """``[4, 3]`` directions (camera axes, z = 1) of the frustum's edges, the image widened by ``margin_px``."""
    left, right, top, bottom = _edge_slopes(camera, margin_px)
    return torch.tensor([[x, y, 1.0] for x in (left, right) for y in (top, bottom)], dtype=torch.float64)


def may_reach_view(scene: GaussianScene, camera: Camera, cam_from_world: torch.Tensor, margin_px: float = MARGIN_PX) -> torch.Tensor:
    """``[N]`` bool: False where the Gaussian cannot touch a pixel of ``camera`` at ``cam_from_world`` ``[4, 4]``.

    Each of the four side planes of the frustum (through the camera centre and an image edge moved
    out by ``margin_px``) and the camera's own plane bound the sphere: it is dropped where its centre
    lies farther than its radius outside any of them.
    """
    pose = cam_from_world.detach().to(device="cpu", dtype=torch.float64)
    normals = frustum_normals(camera, margin_px)
    # signed distances of the centres, world axes: n . (R m + t) = (R^T n) . m + n . t
    in_world, offsets = (normals @ pose[:3, :3]).numpy(), (normals @ pose[:3, 3]).numpy()
    means, scales = (t.detach().cpu().contiguous().numpy() for t in (scene.means, scene.scales))
    kept = np.empty(means.shape[0], np.bool_)
    _spheres_meet_planes(means, scales, in_world, offsets, REACH_SIGMAS, kept)
    return torch.from_numpy(kept).to(scene.means.device)


@njit(cache=True)
def _spheres_meet_planes(means, scales, normals, offsets, reach, kept):
    """``kept [N]``: the sphere of radius ``reach`` times the largest of ``scales [N, 3]`` about ``means
    [N, 3]`` reaches the inner side of every plane ``normals [P, 3] . x + offsets [P] = 0`` (float64
    arithmetic; one pass, no temporaries: 27 ms for 1.6M Gaussians on one thread, torch's ops 106 ms)."""
    for i in range(means.shape[0]):
        radius = reach * max(scales[i, 0], scales[i, 1], scales[i, 2])
        x, y, z = float(means[i, 0]), float(means[i, 1]), float(means[i, 2])
        inside = True
        for k in range(normals.shape[0]):
            if normals[k, 0] * x + normals[k, 1] * y + normals[k, 2] * z + offsets[k] <= -radius:
                inside = False
                break
        kept[i] = inside


def seen_part(scene: GaussianScene, views: Sequence[tuple[Camera, torch.Tensor]]) -> torch.Tensor:
    """``[M]`` int64 indices (ascending, so the map's order is kept) of the Gaussians that may reach
    at least one of ``views`` (camera, cam_from_world ``[4, 4]``)."""
    seen = torch.zeros(scene.means.shape[0], dtype=torch.bool, device=scene.means.device)
    for camera, cam_from_world in views:
        seen |= may_reach_view(scene, camera, cam_from_world)
    return torch.nonzero(seen).squeeze(1)


class ViewNeighbourhood:
    """The part of a map that may reach any view whose frustum lies inside a wider one about an anchor
    view: renders of many nearby poses (a refinement's) read only that part, and each one checks that
    it may (:meth:`covers`), so they equal renders of the whole map.

    The wide frustum is the anchor camera's, widened by ``widen_px`` pixels on each side, with its apex
    moved back along the optical axis by ``setback`` (scene units): a view lies inside it when its
    camera centre does and so do the edge directions of its own frustum (widened by
    :data:`MARGIN_PX`), both cones being convex.
    """

    def __init__(self, scene: GaussianScene, camera: Camera, cam_from_world: torch.Tensor, widen_px: float, setback: float) -> None:
        anchor = cam_from_world.detach().to(device="cpu", dtype=torch.float64).clone()
        anchor[2, 3] += setback  # the camera moved back by setback along its axis: z_camera + setback
        self.apex_from_world = anchor
        self.normals = frustum_normals(camera, widen_px + MARGIN_PX)[:4]  # the side planes; z >= 0 follows for their inside
        kept = may_reach_view(scene, camera, anchor, margin_px=widen_px + MARGIN_PX)
        self.indices = torch.nonzero(kept).squeeze(1)
        self.total = int(kept.shape[0])
        self.part = scene if int(self.indices.shape[0]) == self.total else scene.subset(self.indices.to(scene.means.device))

    def covers(self, camera: Camera, cam_from_world: torch.Tensor) -> bool:
        """Does the frustum of ``camera`` at ``cam_from_world`` ``[4, 4]`` (or each of ``[B, 4, 4]``) lie inside the wide one?"""
        poses = cam_from_world.detach().to(device="cpu", dtype=torch.float64).reshape(-1, 4, 4)
        rotation, translation = self.apex_from_world[:3, :3], self.apex_from_world[:3, 3]
        corners = frustum_corners(camera, MARGIN_PX)  # [4, 3]
        for pose in poses:
            centre = -pose[:3, :3].T @ pose[:3, 3]
            apex = rotation @ centre + translation  # the view's centre in the wide frustum's axes
            directions = corners @ pose[:3, :3] @ rotation.T  # [4, 3]: R_wide R_view^T d, row vectors
            if bool((self.normals @ apex < 0).any()) or bool((directions @ self.normals.T < 0).any()):
                return False
        return True


__all__ = ["may_reach_view", "seen_part", "frustum_normals", "frustum_corners", "ViewNeighbourhood", "REACH_SIGMAS", "MARGIN_PX"]
