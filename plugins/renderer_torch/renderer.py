"""TorchRenderer: the pure-PyTorch implementation of the Renderer interface."""

from __future__ import annotations

from typing import Any

import torch

from lsgsfw.plugin.schema import to_schema
from lsgsfw.interfaces import Renderer
from lsgsfw.interfaces.renderer import batched_render_inputs
from lsgsfw.types import Camera, GaussianScene, RenderOutput

from .config import TorchRendererConfig
from .cull_index import CullIndex, build_cull_index, candidate_gaussians
from .projection import Intrinsics, ProjectedGaussians, cull, project
from .rasterize import rasterize


SMALL_TILE_MAX_EXTENT = 5.5  # px, half size: below it the automatic tile size is 4


class TorchRenderer(Renderer):
    """Tile-based differentiable 3DGS rasterizer (gsplat/Inria conventions) in plain PyTorch.

    Renders on the scene's device and dtype; gradients flow to ``cam_from_world``, the Gaussian
    parameters and ``background``. See :class:`TorchRendererConfig` for the options.
    """

    def __init__(self, cfg: Any = None) -> None:
        self.cfg = to_schema(TorchRendererConfig, cfg)
        if (self.cfg.tile_size < 0 or self.cfg.chunk_elements <= 0 or self.cfg.cull_chunk <= 0
                or self.cfg.cull_index_min_gaussians < 0 or self.cfg.cull_index_chunk <= 0):
            raise ValueError(
                "TorchRendererConfig: tile_size and cull_index_min_gaussians must be >= 0 (0 = automatic / never), "
                f"chunk_elements, cull_chunk and cull_index_chunk positive, got {self.cfg}"
            )
        if self.cfg.near <= 0 or self.cfg.far <= self.cfg.near:
            raise ValueError(f"TorchRendererConfig: need 0 < near < far, got near={self.cfg.near} far={self.cfg.far}")
        self._cull_index: tuple[tuple, CullIndex] | None = None  # (key of the map it was built for, index)

    def project(self, scene: GaussianScene, camera: Camera, cam_from_world: torch.Tensor) -> ProjectedGaussians:
        """Culling and projection of ``scene`` for poses ``[B, 4, 4]`` (the first half of :meth:`render`)."""
        cfg = self.cfg
        if cfg.sh_degree >= 0:
            scene = scene.with_sh_degree(cfg.sh_degree)
        intr = Intrinsics(camera.fx, camera.fy, camera.cx, camera.cy, camera.width, camera.height)
        poses = cam_from_world.to(device=scene.device, dtype=scene.dtype)
        means, scales, opacities = scene.means.detach(), scene.scales.detach(), scene.opacities.detach()
        candidates = None
        if 0 < cfg.cull_index_min_gaussians <= len(scene):
            candidates = candidate_gaussians(self.cull_index_for(scene), poses.detach(), intr, cfg.near, cfg.far, cfg.eps2d)
            means, scales, opacities = (t.index_select(0, candidates) for t in (means, scales, opacities))
        pose_idx, gauss_idx = cull(means, scales, opacities, poses.detach(), intr, cfg.near, cfg.far, cfg.eps2d, cfg.cull_chunk)
        if candidates is not None:
            gauss_idx = candidates.index_select(0, gauss_idx)
        return project(
            scene.means, scene.quats, scene.scales, scene.opacities, scene.sh, poses, intr, pose_idx, gauss_idx,
            cfg.near, cfg.far, cfg.eps2d, cfg.antialiased,
        )

    def cull_index_for(self, scene: GaussianScene) -> CullIndex:
        """The chunk index of ``scene``'s map, kept while its means and scales are the same tensors, unchanged."""
        key = tuple((t.data_ptr(), t._version, tuple(t.shape), t.dtype, t.device) for t in (scene.means, scene.scales))
        if self._cull_index is None or self._cull_index[0] != key:
            self._cull_index = (key, build_cull_index(scene.means.detach(), scene.scales.detach(), self.cfg.cull_index_chunk))
        return self._cull_index[1]

    def tile_size_for(self, proj: ProjectedGaussians) -> int:
        """The configured tile size, or for 0: 4 px tiles when the median alpha >= 1/255 box of the
        Gaussians is under 11 px across, else 8 (measured crossover of forward+backward on the
        benchmark scene: 4 px tiles 8 % faster at 8 px across, 4 % at 12 px, 6 % slower at 16 px)."""
        if self.cfg.tile_size > 0:
            return self.cfg.tile_size
        if len(proj) == 0:
            return 8
        return 4 if float(proj.extents.amax(-1).median()) < SMALL_TILE_MAX_EXTENT else 8

    def render(
        self,
        scene: GaussianScene,
        camera: Camera,
        cam_from_world: torch.Tensor,
        background: torch.Tensor | None = None,
    ) -> RenderOutput:
        batch_shape, poses, background = batched_render_inputs(cam_from_world, background, scene.dtype, scene.device)
        proj = self.project(scene, camera, poses)
        rgb, depth, alpha = rasterize(
            proj, poses.shape[0], camera.width, camera.height, background, self.tile_size_for(proj), self.cfg.chunk_elements
        )
        H, W = camera.height, camera.width
        return RenderOutput(
            rgb=rgb.reshape(*batch_shape, H, W, 3),
            depth=depth.reshape(*batch_shape, H, W),
            alpha=alpha.reshape(*batch_shape, H, W),
            num_visible=len(proj),
        )
