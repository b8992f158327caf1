"""The Refiner interface: Phase 3, photometric 6-DoF pose refinement."""

from __future__ import annotations

from abc import ABC, abstractmethod

import torch

from typing import Sequence

from ..types import Camera, GaussianScene, RefineResult, View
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
        references: Sequence[View] = (),
    ) -> RefineResult:
        """Refine ``init_cam_from_world`` ``[4, 4]`` for the query image ``[H, W, 3]``.

        ``references`` are database views near the initial pose, photos loaded, poses known
        (``pipeline.refine_photos``); a refiner may compare the query with them or ignore them. The
        pipeline passes the keyword only when it has some, so a refiner without it still runs.

        Returns the best-loss pose and the per-iteration pose and loss history. A non-finite
        loss or gradient stops the refinement and keeps the best pose so far.
        """
