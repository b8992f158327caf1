"""One photo of the photo world: cast the supersampled rays, shade them, develop the sensor image."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import trace
from .camera import box_filter, camera_rays, develop
from .materials import SEMANTIC_NAMES
from .params import PhotoWorldParams
from .scene import PhotoScene
from .shading import Day, shade


@dataclass
class PhotoFrame:
    """``image [H, W, 3]`` float32 photo; ``radiance [H, W, 3]`` before the sensor; ``depth [H, W]``
    mean z-depth of the sub-samples that hit something (0: sky only); ``semantic [H, W]`` uint8
    class most sub-samples saw (:data:`SEMANTIC_NAMES`)."""

    image: np.ndarray
    radiance: np.ndarray
    depth: np.ndarray
    semantic: np.ndarray


def cast(scene: PhotoScene, K: np.ndarray, cam_from_world: np.ndarray, grid: trace.RayGrid, motion: np.ndarray | None = None, s: int = 1, margin_px: float = 1.0):
    """First hits of the grid's camera rays: (origins, directions ``[n, 3]``, :class:`trace.Hits`)."""
    o, d = camera_rays(K, cam_from_world, grid, motion, s)
    pairs = trace.camera_pairs(trace.primitive_bounds(scene), K, cam_from_world, grid, margin_px)
    return o, d, trace.closest_hits(scene, o, d, pairs)


def motion_blur_vector(cam_from_world: np.ndarray, direction: np.ndarray | None, K: np.ndarray, blur_px: float) -> np.ndarray | None:
    """``[3]`` camera travel over the exposure: ``blur_px`` pixels at the ground along the horizontal
    ``direction`` of flight (None or zero: no blur)."""
    if direction is None or blur_px <= 0 or not np.any(direction):
        return None
    centre = -cam_from_world[:3, :3].T @ cam_from_world[:3, 3]
    ground_distance = max(float(centre[2]), 1.0)
    unit = np.asarray(direction, dtype=np.float64) / np.linalg.norm(direction)
    return unit * blur_px * ground_distance / float(K[0, 0])


def render_photo(
    scene: PhotoScene,
    K: np.ndarray,
    cam_from_world: np.ndarray,
    width: int,
    height: int,
    day: Day,
    photo: PhotoWorldParams,
    rng: np.random.Generator,
    flight_direction: np.ndarray | None = None,
) -> PhotoFrame:
    """The photo of pose ``cam_from_world [4, 4]`` (intrinsics ``K [3, 3]``) on ``day``.

    ``rng`` draws the sensor noise; ``flight_direction [3]`` (world) gives the motion blur's
    direction (None: no blur).
    """
    s = photo.supersample
    K = np.asarray(K, dtype=np.float64)
    pose = np.asarray(cam_from_world, dtype=np.float64)
    grid = trace.RayGrid.supersampled(width, height, s)
    motion = motion_blur_vector(pose, flight_direction, K, photo.motion_blur_px)
    o, d, hits = cast(scene, K, pose, grid, motion, s, margin_px=1.0 + photo.motion_blur_px)
    radiance, semantic = shade(scene, day, hits, o, d)
    pixel_radiance = box_filter(radiance, height, width, s)
    depth_sum = box_filter(np.where(np.isfinite(hits.t), hits.t, 0.0)[:, None], height, width, s)[..., 0]
    hit_share = box_filter(np.isfinite(hits.t).astype(np.float64)[:, None], height, width, s)[..., 0]
    depth = np.where(hit_share > 0, depth_sum / np.maximum(hit_share, 1e-12), 0.0)
    votes = box_filter(np.eye(len(SEMANTIC_NAMES))[semantic], height, width, s)  # [H, W, classes]
    image = develop(pixel_radiance, day, photo.vignetting, photo.read_noise, photo.shot_noise, rng)
    return PhotoFrame(image, pixel_radiance.astype(np.float32), depth.astype(np.float32), votes.argmax(-1).astype(np.uint8))
