"""Database augmentation: views rendered from the map at midpoints of consecutive database poses."""

from __future__ import annotations

from typing import Sequence

import torch

from lsgsfw.geometry import pose_midpoint
from lsgsfw.interfaces import Renderer
from lsgsfw.types import Camera, GaussianScene, View


def render_image(renderer: Renderer, scene: GaussianScene, camera: Camera, cam_from_world: torch.Tensor) -> torch.Tensor:
    """``[H, W, 3]`` float32 RGB in [0, 1] of ``scene`` (no gradients)."""
    with torch.no_grad():
        dtype = scene.dtype if scene is not None else torch.float32
        out = renderer.render(scene, camera, cam_from_world.to(dtype))
    return out.rgb.detach().float().clamp(0, 1).cpu()


def midpoint_views(database: Sequence[View], scene: GaussianScene, renderer: Renderer) -> list[View]:
    """One rendered view between each pair of consecutive database views (names sorted).

    The pose is the geometric midpoint (centre midpoint, rotation slerp) and the camera is the
    first view's. The image is rendered lazily by the view's loader (at full resolution).
    """
    ordered = sorted((v for v in database if v.source == "real"), key=lambda v: v.name)
    views = []
    for first, second in zip(ordered[:-1], ordered[1:]):
        if first.cam_from_world is None or second.cam_from_world is None:
            raise ValueError(f"database views {first.name!r} and {second.name!r} need poses for augmentation")
        pose = pose_midpoint(first.cam_from_world.double(), second.cam_from_world.double())  # [4, 4]
        camera = first.camera

        def loader(camera: Camera = camera, pose: torch.Tensor = pose) -> torch.Tensor:
            return render_image(renderer, scene, camera, pose)

        views.append(
            View(
                name=f"rendered:{first.name}+{second.name}",
                camera=camera,
                cam_from_world=pose,
                source="rendered",
                loader=loader,
                metadata={"between": [first.name, second.name]},
            )
        )
    return views
