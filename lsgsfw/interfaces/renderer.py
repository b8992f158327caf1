"""The Renderer interface: a differentiable 3DGS renderer."""

from __future__ import annotations

from abc import ABC, abstractmethod

import torch

from ..types import Camera, GaussianScene, RenderOutput


class Renderer(ABC):
    """Renders a GaussianScene from one camera at one or several poses.

    Implementations must be differentiable with respect to ``cam_from_world`` (the refiner
    back-propagates through a se(3) increment left-multiplied on it) and should be with respect
    to the Gaussian parameters.

    ``supported_devices`` names the device types (``torch.device.type``) it renders on; the
    pipeline refuses ``pipeline.device`` values outside them at start (:mod:`lsgsfw.devices`).
    """

    supported_devices: tuple[str, ...] = ("cpu",)

    @abstractmethod
    def render(
        self,
        scene: GaussianScene,
        camera: Camera,
        cam_from_world: torch.Tensor,
        background: torch.Tensor | None = None,
    ) -> RenderOutput:
        """Render ``scene``.

        Args:
            scene: the map (activated parameters).
            camera: intrinsics and image size ``W x H``.
            cam_from_world: ``[4, 4]`` or ``[B, 4, 4]`` world-to-camera poses.
            background: ``[3]`` colour composited behind the Gaussians (default black).

        Returns:
            RenderOutput with ``rgb [..., H, W, 3]``, expected ``depth [..., H, W]`` and
            ``alpha [..., H, W]``, leading dims as in ``cam_from_world``.
        """
