"""The RelPose interface: Phase 2a, relative rotation and the centre-patch correspondence."""

from __future__ import annotations

from abc import ABC, abstractmethod

import torch

from ..types import Camera, RelPoseEstimate


class RelPose(ABC):
    """Estimates ``query_from_ref`` and where the query's central patch lies in the reference."""

    @abstractmethod
    def estimate(
        self,
        query: torch.Tensor,
        query_camera: Camera,
        reference: torch.Tensor,
        reference_camera: Camera,
    ) -> RelPoseEstimate:
        """Relative pose of two images ``[H, W, 3]`` (any sizes; cameras give their K).

        Must not raise on hard inputs (textureless, no overlap): return a low ``confidence``
        instead, with the reason in ``diagnostics``.
        """
