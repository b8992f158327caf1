"""Phase 3 checked against Phase 2's geometry: the refined pose pulled back into what the correspondences accept.

The photometric refinement can settle where the map renders best but the scene is not: on flat
ground seen through a long lens a biased map moves it along the tilt / shift valley (README, "The
survey layouts as a photo world"). A structure-based searcher (PnP) knows 2D-3D correspondences that
fix the pose in other directions. :class:`PoseCheck` holds them with the pose that fits them best;
its :meth:`PoseCheck.chi2` is the increase of the squared reprojection errors over that optimum in
units of their residual variance, which for a pose the correspondences explain follows a chi-square
law with 6 degrees of freedom. :meth:`PoseCheck.pull_back` moves a pose the correspondences reject
(above a threshold, e.g. 16.8: their 1 % level) back along the geodesic towards the optimum, just
far enough: a move along a direction the correspondences leave open (the valley) is kept, a move
across the directions they fix is undone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from .geometry import pose_midpoint
from .geometry.projection import project_to_pixels
from .types import Camera

MIN_CORRESPONDENCES = 12  # fewer leave the residual variance too uncertain to test against
BISECTION_STEPS = 30


@dataclass
class PoseCheck:
    """Correspondences ``points_world [n, 3]`` <-> ``pixels [n, 2]`` (float64; pixel centres at +0.5)
    in ``camera``, and the cam_from_world ``best [4, 4]`` that minimises their reprojection error."""

    points_world: torch.Tensor
    pixels: torch.Tensor
    camera: Camera
    best: torch.Tensor

    def __post_init__(self) -> None:
        if self.points_world.shape[0] < MIN_CORRESPONDENCES:
            raise ValueError(f"a pose check needs at least {MIN_CORRESPONDENCES} correspondences, got {self.points_world.shape[0]}")
        self.best = self.best.double()
        residual = self.squared_errors(self.best)
        self._base = float(residual.sum())
        # the residual variance per point, 6 pose parameters fitted: floored so that exact synthetic
        # correspondences do not make every other pose infinitely unlikely
        self.variance = max(self._base / (residual.shape[0] - 6), 1e-6)

    def squared_errors(self, cam_from_world: torch.Tensor) -> torch.Tensor:
        """``[n]`` squared reprojection errors (px²) with ``cam_from_world [4, 4]``; inf behind the camera."""
        pose = cam_from_world.double().cpu()
        in_camera = self.points_world @ pose[:3, :3].T + pose[:3, 3]
        u, v, in_front = project_to_pixels(in_camera, self.camera)
        squared = (u - self.pixels[:, 0]) ** 2 + (v - self.pixels[:, 1]) ** 2
        return torch.where(in_front, squared, torch.full_like(squared, math.inf))

    def chi2(self, cam_from_world: torch.Tensor) -> float:
        """How much worse than the best pose ``cam_from_world`` explains the correspondences, in units of
        their residual variance (0 at :attr:`best`; chi-square with 6 degrees of freedom for a pose
        they explain)."""
        return (float(self.squared_errors(cam_from_world).sum()) - self._base) / self.variance

    def pull_back(self, cam_from_world: torch.Tensor, threshold: float) -> tuple[torch.Tensor, float, float]:
        """(pose, t, chi2 of ``cam_from_world``): ``cam_from_world`` itself (t = 1) when its chi2 is at most
        ``threshold``, else the point ``t`` in [0, 1) of the geodesic from :attr:`best` to it
        (:func:`lsgsfw.geometry.pose_midpoint`: rotation by slerp, centre on the line) farthest from
        :attr:`best` whose chi2 is at most ``threshold``."""
        target = cam_from_world.double().cpu()
        chi2 = self.chi2(target)
        if not chi2 > threshold:  # also keeps the pose when chi2 is NaN: no evidence against it
            return target, 1.0, chi2
        inside, outside = 0.0, 1.0
        for _ in range(BISECTION_STEPS):  # chi2 grows along the geodesic away from the optimum
            middle = 0.5 * (inside + outside)
            if self.chi2(pose_midpoint(self.best, target, middle)) > threshold:
                outside = middle
            else:
                inside = middle
        return pose_midpoint(self.best, target, inside), inside, chi2


__all__ = ["PoseCheck", "MIN_CORRESPONDENCES"]
