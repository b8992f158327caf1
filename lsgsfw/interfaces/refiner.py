"""The Refiner interface: Phase 3, photometric 6-DoF pose refinement."""

from __future__ import annotations

from abc import ABC, abstractmethod

import torch

from ..types import Camera, GaussianScene, RefineResult
from .renderer import Renderer


class Refiner(ABC):
    """Refines a pose by minimising a photometric loss between query and render."""

    @abstractmethod
    def refine(
        self,
        query: torch.Tensor,
        camera: Camera,
        init_cam_from_world: torch.Tensor,
        scene: GaussianScene,
        renderer: Renderer,
    ) -> RefineResult:
        """Refine ``init_cam_from_world`` ``[4, 4]`` for the query image ``[H, W, 3]``.

        Returns the best-loss pose and the per-iteration pose and loss history. A non-finite
        loss or gradient stops the refinement and keeps the best pose so far.
        """
