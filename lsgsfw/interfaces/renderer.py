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
    #: True where :meth:`render` also takes ``pixels`` (keyword, ``[H, W]`` or ``[B, H, W]`` bool): the
    #: pixels the caller reads. The others may come back as the background (alpha 0, depth 0), which
    #: saves their compositing; the wanted ones must be what a render without ``pixels`` gives. The
    #: refiner passes its mask so to a renderer that declares it, and to no other.
    renders_pixel_subsets: bool = False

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


def batched_render_inputs(
    cam_from_world: torch.Tensor, background: torch.Tensor | None, dtype: torch.dtype, device: torch.device
) -> tuple[tuple[int, ...], torch.Tensor, torch.Tensor]:
    """The inputs of :meth:`Renderer.render` in the form every renderer works on.

    Returns the leading dims of ``cam_from_world`` (to reshape the outputs back), the poses as
    ``[B, 4, 4]`` and the background as ``[3]`` (black when None), both in ``dtype`` on ``device``.
    Raises ValueError naming the shape when ``cam_from_world`` is not ``[..., 4, 4]``.
    """
    if cam_from_world.shape[-2:] != (4, 4):
        raise ValueError(f"cam_from_world must be [4, 4] or [B, 4, 4], got {tuple(cam_from_world.shape)}")
    poses = cam_from_world.reshape(-1, 4, 4).to(device=device, dtype=dtype)
    if background is None:
        background = torch.zeros(3, dtype=dtype, device=device)
    background = torch.as_tensor(background).to(device=device, dtype=dtype).reshape(3)
    return tuple(cam_from_world.shape[:-2]), poses, background
