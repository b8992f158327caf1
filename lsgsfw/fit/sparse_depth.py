"""A depth term of the fit from the sparse points it started from (``fit.depth_weight``).

With few views, a Gaussian seen by one or two photos can sit anywhere along their rays and still
match them; from a held-out view it is then in the wrong place. The sparse points (the dataset's,
or those triangulated from the photos) know the depth of the surfaces they lie on: each training
view's rendered expected depth at the pixels where points project is pulled towards the points'
depth, relative to that depth. Points the view does not see (behind a roof, a tree) disagree with
the render by more than :data:`RELATIVE_CUTOFF` and are left out, as are pixels the map barely covers.
"""

from __future__ import annotations

import torch

from ..geometry.projection import project_to_pixels
from ..types import View

RELATIVE_CUTOFF = 0.05  # |rendered - point| / point depth beyond this: another surface (occluded), not a depth error
MIN_ALPHA = 0.5  # the expected depth of a pixel the map barely covers says little


class SparseDepth:
    """Per training view, the flat pixel indices ``[K]`` (long) and depths ``[K]`` of the points
    ``[P, 3]`` (world) that project into it in front of the camera."""

    def __init__(self, points: torch.Tensor, views: list[View]) -> None:
        self.points = points.detach().float()
        self.targets = [self._project(view) for view in views]

    def _project(self, view: View) -> tuple[torch.Tensor, torch.Tensor]:
        camera, pose = view.camera, view.cam_from_world.float()
        in_camera = self.points @ pose[:3, :3].T + pose[:3, 3]  # [P, 3]
        u, v, in_front = project_to_pixels(in_camera, camera)
        inside = in_front & (u >= 0) & (u < camera.width) & (v >= 0) & (v < camera.height)
        pixel = v[inside].floor().long() * camera.width + u[inside].floor().long()
        return pixel, in_camera[inside, 2]

    def loss(self, view_index: int, depth: torch.Tensor, alpha: torch.Tensor) -> torch.Tensor:
        """Mean relative depth error (scalar, differentiable to ``depth``) of view ``view_index``'s
        points against its rendered ``depth`` and ``alpha`` ``[H, W]``; 0 where none is usable."""
        pixel, target = self.targets[view_index]
        rendered = depth.reshape(-1)[pixel]
        relative = (rendered - target).abs() / target
        usable = (alpha.reshape(-1)[pixel] >= MIN_ALPHA) & (relative.detach() < RELATIVE_CUTOFF)
        if not bool(usable.any()):
            return depth.sum() * 0.0  # keeps the graph: the step's backward runs as usual
        return relative[usable].mean()
