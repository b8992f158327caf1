"""Config schema of the ``torch`` renderer."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class TorchRendererConfig:
    """Options of :class:`TorchRenderer` (pure-PyTorch tile-based 3DGS rasterizer).

    Attributes:
        near, far: Gaussians whose mean depth is outside ``(near, far)`` are culled.
        eps2d: low-pass filter added to the diagonal of every 2D covariance (pixels^2).
        antialiased: multiply opacities by ``sqrt(det(S) / det(S + eps2d I))`` (gsplat/Mip-Splatting
            "antialiased" mode); off reproduces the original 3DGS rasterizer.
        sh_degree: SH bands used for colour; -1 = all bands the scene has.
        tile_size: tile edge in pixels; each (tile, Gaussian) pair evaluates ``tile_size^2`` pixels.
            0 = per render: 4 when the median Gaussian is smaller than 11 px across, else 8 (the
            image does not depend on it, only the speed).
        chunk_elements: (tile, Gaussian) x pixel evaluations per compositing block; bounds peak
            memory, and small blocks stay in the CPU caches (2^18 was fastest on a 2-core Xeon).
        cull_chunk: Gaussians per chunk of the first (cheap, gradient-free) culling pass.
        cull_index_min_gaussians: maps with at least this many Gaussians are culled chunk by chunk
            first (an index of spatially compact chunks, built once per map and rebuilt when its
            means or scales change; 0.2 s for 1M Gaussians), so that a render costs what is
            visible, not the map size (the synthetic 142k map: 5-9 % faster renders); 0 = never.
        cull_index_chunk: Gaussians per chunk of that index.
    """

    name: str = "torch"
    near: float = 0.01
    far: float = 1e10
    eps2d: float = 0.3
    antialiased: bool = False
    sh_degree: int = -1
    tile_size: int = 0
    chunk_elements: int = 262_144
    cull_chunk: int = 1_000_000
    cull_index_min_gaussians: int = 65_536
    cull_index_chunk: int = 64
