"""Config schema of the ``compiled`` renderer."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class CompiledRendererConfig:
    """Options of :class:`CompiledRenderer` (numba tile rasterizer, the semantics of ``renderer=torch``).

    Attributes:
        near, far: Gaussians whose mean depth is outside ``(near, far)`` are culled.
        eps2d: low-pass filter added to the diagonal of every 2D covariance (pixels^2).
        antialiased: multiply opacities by ``sqrt(det(S) / det(S + eps2d I))`` (gsplat/Mip-Splatting
            "antialiased" mode); off reproduces the original 3DGS rasterizer.
        sh_degree: SH bands used for colour; -1 = all bands the scene has.
        tile_size: tile edge in pixels, 1..32 (the image does not depend on it, only the speed).
        num_threads: kernel threads; 0 = ``torch.get_num_threads()`` (the pipeline's setting).
    """

    name: str = "compiled"
    near: float = 0.01
    far: float = 1e10
    eps2d: float = 0.3
    antialiased: bool = False
    sh_degree: int = -1
    tile_size: int = 8
    num_threads: int = 0
