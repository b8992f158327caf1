"""What Adam optimises in the refinement: two readings of "refine the pose on the Lie algebra".

* :class:`IncrementParameters` (``pose_parameters=increment``, the default and the paper's update
  ``R <- exp([phi]x) R``): one cumulative increment ``xi = [rho, phi]`` left-multiplied onto the
  initial pose; ``rho`` in units of the median rendered depth (``translation_scale=median_depth``)
  and the rotation about the camera centre or a point ahead of it (``rotation_pivot``).
* :class:`AbsoluteParameters` (``pose_parameters=absolute``, the released code,
  ``src/models/pose_render_optimizer.py``): the so(3) vector of the world-from-camera rotation and
  the camera centre, both in scene units, optimised directly.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import torch

from lsgsfw.geometry import apply_increment, camera_center, make_pose, pose_from_rotation_center, so3_exp, so3_log


class PoseParameters(ABC):
    """The optimised tensors and the ``cam_from_world`` ``[4, 4]`` (float64) they give."""

    depth_scale: float | None = None  # the translation unit, where there is one

    @abstractmethod
    def parameters(self) -> list[torch.Tensor]:
        """The leaf tensors Adam updates."""

    @abstractmethod
    def pose(self) -> torch.Tensor:
        """The current ``cam_from_world`` ``[4, 4]`` float64, differentiable in :meth:`parameters`."""

    def calibrate(self, depth: torch.Tensor, alpha: torch.Tensor) -> None:
        """Called once with the render at the initial pose (``depth``, ``alpha`` ``[h, w]``)."""

    def gradients(self) -> list[torch.Tensor | None]:
        return [p.grad for p in self.parameters()]

    def gradients_finite(self) -> bool:
        return all(g is not None and bool(torch.isfinite(g).all()) for g in self.gradients())


def median_depth(depth: torch.Tensor, alpha: torch.Tensor) -> float:
    """Median expected depth over the pixels rendered with alpha >= 0.5 (1.0 when there are none)."""
    seen = (alpha >= 0.5) & (depth > 0) & torch.isfinite(depth)
    return float(depth[seen].median()) if seen.any() else 1.0


class IncrementParameters(PoseParameters):
    """``xi = [rho (depth units), phi (rad)]`` ``[6]`` on the initial pose; see the module doc."""

    def __init__(self, init: torch.Tensor, cfg: Any) -> None:
        self.init = init  # [4, 4] float64
        self.scale_by_depth = cfg.translation_scale == "median_depth"
        self.pivot = cfg.rotation_pivot
        self.depth_scale = 1.0
        self.increment = torch.zeros(6, dtype=torch.float64, requires_grad=True)

    def parameters(self) -> list[torch.Tensor]:
        return [self.increment]

    def calibrate(self, depth: torch.Tensor, alpha: torch.Tensor) -> None:
        if self.scale_by_depth:
            self.depth_scale = median_depth(depth, alpha)

    def pose(self) -> torch.Tensor:
        rho, phi = self.increment[:3] * self.depth_scale, self.increment[3:]
        if self.pivot == "scene":
            # rotate about the point at the median depth on the optical axis: moving along the
            # tilt / lateral-shift ambiguity is then one parameter, not two that must cancel
            rotation = so3_exp(phi)
            pivot = torch.tensor([0.0, 0.0, self.depth_scale], dtype=torch.float64)
            return make_pose(rotation, pivot - rotation @ pivot + rho) @ self.init
        return apply_increment(torch.cat([rho, phi]), self.init)


class AbsoluteParameters(PoseParameters):
    """``log R_wc`` ``[3]`` and the camera centre ``[3]`` in scene units (no translation unit)."""

    def __init__(self, init: torch.Tensor, cfg: Any) -> None:
        self.log_rotation = so3_log(init[:3, :3].T).detach().clone().requires_grad_(True)
        self.center = camera_center(init).detach().clone().requires_grad_(True)

    def parameters(self) -> list[torch.Tensor]:
        return [self.log_rotation, self.center]

    def pose(self) -> torch.Tensor:
        return pose_from_rotation_center(so3_exp(self.log_rotation).T, self.center)


POSE_PARAMETERS = {"increment": IncrementParameters, "absolute": AbsoluteParameters}
