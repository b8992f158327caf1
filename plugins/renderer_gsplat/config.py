"""Config schema of the ``gsplat`` renderer."""

from __future__ import annotations

from dataclasses import dataclass

from lsgsfw.config_checks import choice

#: ``auto``: gsplat's CUDA kernels for a scene on a CUDA device, else the torch reference path;
#: ``cuda``: the kernels only (a CPU scene is refused); ``torch_reference``: always the slow
#: pure-PyTorch check path (:mod:`.torch_reference`), also on a GPU.
BACKENDS = ("auto", "cuda", "torch_reference")


@dataclass
class GsplatRendererConfig:
    """Options of :class:`GsplatRenderer` (gsplat's ``rasterization``; the same rules as ``renderer=torch``).

    Attributes:
        backend: one of :data:`BACKENDS`.
        near, far: gsplat's ``near_plane`` / ``far_plane``: Gaussians whose mean depth is outside are culled.
        eps2d: low-pass filter added to the diagonal of every 2D covariance (pixels^2).
        antialiased: gsplat's ``rasterize_mode="antialiased"`` (opacity times sqrt(det(S) / det(S + eps2d I))).
        sh_degree: SH bands used for colour; -1 = all bands the scene has.
        tile_size: gsplat's tile edge in pixels (the image does not depend on it).
    """

    name: str = "gsplat"
    backend: str = choice("auto", BACKENDS)
    near: float = 0.01
    far: float = 1e10
    eps2d: float = 0.3
    antialiased: bool = False
    sh_degree: int = -1
    tile_size: int = 16
