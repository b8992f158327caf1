"""Database photos warped into the query through the map's depth: a Phase-3 term in real colours.

The render-vs-query loss inherits the map's colour and blur errors. Where the ground is nearly
planar and the lens narrow, those errors can move the loss's minimum along the tilt / lateral-shift
valley (issue 18's fields scene: the Phase-3 pose often scores lower than the truth). The database
photos have the scene's true colours; the map supplies only geometry: each query pixel is lifted
with the depth rendered at the current pose, moved into a database camera and the photo is sampled
there (the residual of direct image alignment). A wrong pose moves the sample points and raises
the residual, whatever the map's colours.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from lsgsfw.geometry.projection import project_to_pixels
from lsgsfw.imaging import scale_image_and_camera
from lsgsfw.types import Camera, View

# a reference whose warp covers less of the loss's pixels than this is left out at that pose
MIN_OVERLAP = 0.05


@dataclass
class ReferencePhoto:
    """A database photo at one pyramid level's resolution."""

    name: str
    image: torch.Tensor  # [h, w, 3]
    camera: Camera
    cam_from_world: torch.Tensor  # [4, 4] float64


def pixel_rays(camera: Camera, dtype: torch.dtype = torch.float64) -> torch.Tensor:
    """``[h, w, 3]`` rays ``(x, y, 1)`` in camera axes through the pixel centres (+0.5)."""
    ys = torch.arange(camera.height, dtype=dtype) + 0.5
    xs = torch.arange(camera.width, dtype=dtype) + 0.5
    y, x = torch.meshgrid(ys, xs, indexing="ij")
    return torch.stack([(x - camera.cx) / camera.fx, (y - camera.cy) / camera.fy, torch.ones_like(x)], -1)


def _in_reference(reference: ReferencePhoto, rays: torch.Tensor, depth: torch.Tensor, cam_from_world: torch.Tensor):
    """The query pixels' 3D points (``rays`` ``[h, w, 3]`` times the z-``depth`` ``[h, w]`` at the pose
    ``cam_from_world`` ``[4, 4]``) in the reference camera: pixel coordinates ``u, v``, depth ``z``
    ``[h, w]`` and whether each is in front and inside its image (one pixel inside the border, for
    bilinear samples)."""
    points_cam = rays * depth.to(rays.dtype)[..., None]
    rotation, translation = cam_from_world[:3, :3], cam_from_world[:3, 3]
    points_world = (points_cam - translation) @ rotation  # R^T (p - t), row vectors
    ref_rotation, ref_translation = reference.cam_from_world[:3, :3], reference.cam_from_world[:3, 3]
    points_ref = points_world @ ref_rotation.T + ref_translation
    cam = reference.camera
    u, v, in_front = project_to_pixels(points_ref, cam)
    inside = in_front & (u >= 1.0) & (u <= cam.width - 1.0) & (v >= 1.0) & (v <= cam.height - 1.0)
    return u, v, points_ref[..., 2], inside


def _sample(image: torch.Tensor, u: torch.Tensor, v: torch.Tensor, width: int, height: int) -> torch.Tensor:
    """``image`` ``[H, W, C]`` sampled bilinearly at pixel coordinates ``u, v`` ``[h, w]``: ``[h, w, C]``
    (grid_sample's align_corners=False puts pixel centres at +0.5, as ours)."""
    grid = torch.stack([2.0 * u / width - 1.0, 2.0 * v / height - 1.0], -1)
    sampled = F.grid_sample(image.permute(2, 0, 1)[None], grid[None].to(image.dtype), mode="bilinear",
                            padding_mode="border", align_corners=False)
    return sampled[0].permute(1, 2, 0)


def warp_reference(reference: ReferencePhoto, rays: torch.Tensor, depth: torch.Tensor, cam_from_world: torch.Tensor,
                   reference_depth: torch.Tensor | None = None, tolerance: float = 0.03) -> tuple[torch.Tensor, torch.Tensor]:
    """The reference photo sampled at the query pixels' 3D points.

    Args:
        rays: ``[h, w, 3]`` query pixel rays (:func:`pixel_rays` of the query camera).
        depth: ``[h, w]`` z-depth of each query pixel (the map's expected depth).
        cam_from_world: ``[4, 4]`` query pose; the warp is differentiable in it.
        reference_depth: ``[H, W]`` the map's z-depth rendered at the reference pose, or None. Given, a
            point more than ``tolerance`` of it behind the map's surface there does not count as seen:
            the warp samples the occluder's colour there, a disagreement that is not the map's error.

    Returns:
        ``[h, w, 3]`` warped colours and ``[h, w]`` bool: in front of the reference camera and inside
        its image (bilinear samples stay one pixel inside the border), and not hidden in it when
        ``reference_depth`` is given.
    """
    u, v, z, inside = _in_reference(reference, rays, depth, cam_from_world)
    cam = reference.camera
    if reference_depth is not None:
        surface = _sample(reference_depth.to(rays.dtype)[..., None], u, v, cam.width, cam.height)[..., 0]
        inside = inside & (z <= surface * (1.0 + tolerance))
    return _sample(reference.image, u, v, cam.width, cam.height), inside


class ReferencePhotos:
    """The database photos handed to one refinement, scaled once per pyramid level."""

    def __init__(self, views: list[View]) -> None:
        self.views = list(views)
        self._images = {view.name: view.load_image() for view in self.views}
        self._levels: dict[tuple[int, int], tuple[torch.Tensor, list[ReferencePhoto]]] = {}

    def __len__(self) -> int:
        return len(self.views)

    def at(self, camera: Camera, dtype: torch.dtype, device: torch.device | str = "cpu") -> tuple[torch.Tensor, list[ReferencePhoto]]:
        """Query rays ``[h, w, 3]`` and the photos for the query level ``camera``: each photo scaled
        to that level's width (never up), so a coarse level samples coarse photos; on ``device``
        (where the renders are)."""
        key = (camera.width, camera.height)
        if key not in self._levels:
            photos = []
            for view in self.views:
                factor = min(1.0, camera.width / max(1, view.camera.width))
                image, scaled = scale_image_and_camera(self._images[view.name], view.camera, factor)
                photos.append(ReferencePhoto(view.name, image.to(device, dtype), scaled, view.cam_from_world.to(device, torch.float64)))
            self._levels[key] = (pixel_rays(camera).to(device), photos)
        return self._levels[key]
