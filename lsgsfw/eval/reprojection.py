"""Reprojection-equivalent pose error: how far an estimated pose moves the true view's surface in the image.

A rotation and a centre error do not compare across altitudes and lenses, and over flat ground a
tilt and a sideways shift of the camera nearly cancel in the image (the tilt / shift valley): a
0.15° / 0.35 m error at 130 m with a 40° lens moves the ground by about 0.1 px. This error says
what a user sees: the map's surface, as seen from the true pose (the map rendered there: expected
depth where alpha >= 0.5), is projected with the true and with the estimated pose, and the median
over those pixels of the distance between the two projections, in pixels, is the error. The median
keeps a few pixels of a floater (a wrong depth) from deciding it.
"""

from __future__ import annotations

import logging
import math

import torch

from ..geometry.projection import pixel_ray_camera, project_to_pixels
from ..geometry.se3 import invert_pose
from ..types import Camera

log = logging.getLogger(__name__)

SURFACE_MIN_ALPHA = 0.5  # expected depth is unreliable where the map covers a pixel only partly


def view_surface(depth: torch.Tensor, alpha: torch.Tensor, camera: Camera,
                 min_alpha: float = SURFACE_MIN_ALPHA) -> tuple[torch.Tensor, torch.Tensor]:
    """(pixel centres ``[n, 2]``, camera-frame points ``[n, 3]``), float64, of the pixels of a render
    (``depth``, ``alpha`` ``[H, W]``: expected depth) with alpha >= ``min_alpha`` and a finite,
    positive depth."""
    depth, alpha = depth.detach().double().cpu(), alpha.detach().double().cpu()
    keep = (alpha >= min_alpha) & (depth > 0) & torch.isfinite(depth)  # [H, W]
    rows, cols = torch.nonzero(keep, as_tuple=True)
    pixels = torch.stack([cols.double() + 0.5, rows.double() + 0.5], -1)  # [n, 2]
    return pixels, pixel_ray_camera(pixels, camera) * depth[rows, cols][:, None]


def displacement_px(pixels: torch.Tensor, points_camera: torch.Tensor, camera: Camera,
                    estimate: torch.Tensor, truth: torch.Tensor) -> torch.Tensor:
    """``[n]`` image distance (px) between where the points (``points_camera [n, 3]`` in the frame of
    the camera at ``truth``, seen at ``pixels [n, 2]``) are and where the cam_from_world ``estimate``
    ``[4, 4]`` projects them; inf for a point behind the estimated camera."""
    estimate_from_truth = estimate.double().cpu() @ invert_pose(truth.double().cpu())  # [4, 4]
    moved = points_camera @ estimate_from_truth[:3, :3].T + estimate_from_truth[:3, 3]  # [n, 3]
    u, v, in_front = project_to_pixels(moved, camera)
    distance = torch.hypot(u - pixels[:, 0], v - pixels[:, 1])
    return torch.where(in_front, distance, torch.full_like(distance, math.inf))


def reprojection_error_px(pixels: torch.Tensor, points_camera: torch.Tensor, camera: Camera,
                          estimate: torch.Tensor, truth: torch.Tensor) -> float | None:
    """Median of :func:`displacement_px` over the surface points; None without any point."""
    if pixels.shape[0] == 0:
        return None
    return float(displacement_px(pixels, points_camera, camera, estimate, truth).median())


@torch.no_grad()
def phase_reprojection_px(scene, renderer, camera: Camera, truth: torch.Tensor,
                          poses: dict[int, torch.Tensor]) -> dict[int, float | None]:
    """``{phase: reprojection error (px)}`` of each estimated cam_from_world ``[4, 4]`` in ``poses``,
    the surface taken from ``scene`` rendered by ``renderer`` at the true pose ``truth [4, 4]``."""
    out = renderer.render(scene, camera, truth.to(device=scene.means.device, dtype=scene.dtype))
    height, width = camera.height, camera.width
    pixels, points = view_surface(out.depth.reshape(height, width), out.alpha.reshape(height, width), camera)
    return {phase: reprojection_error_px(pixels, points, camera, pose, truth) for phase, pose in poses.items()}


def score_reprojection(scene, renderer, camera: Camera, truth: torch.Tensor | None,
                       poses: dict[int, torch.Tensor]) -> dict[int, float | None]:
    """:func:`phase_reprojection_px`, or ``{}`` without ground truth or poses; an error of the render
    is logged and gives ``{}``: a query's result is never lost to its score."""
    if truth is None or not poses:
        return {}
    try:
        return phase_reprojection_px(scene, renderer, camera, truth, poses)
    except Exception as error:  # noqa: BLE001 -- the pose is kept, only its pixel score is missing
        log.warning("reprojection error not scored: %s: %s", type(error).__name__, error)
        return {}


__all__ = ["view_surface", "displacement_px", "reprojection_error_px", "phase_reprojection_px", "score_reprojection",
           "SURFACE_MIN_ALPHA"]
