"""CompiledRenderer: the numba implementation of the Renderer interface."""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
import torch

from lsgsfw.interfaces import Renderer
from lsgsfw.interfaces.renderer import batched_render_inputs
from lsgsfw.plugin.schema import to_schema
from lsgsfw.types import Camera, GaussianScene, RenderOutput

from .config import CompiledRendererConfig
from .functions import RenderGaussians, View
from .raster_kernels import TILE_MAX


class CompiledRenderer(Renderer):
    """Tile-based differentiable 3DGS rasterizer in numba kernels with a hand-written backward.

    The same semantics as ``renderer=torch`` (0.99 alpha clamp, 1/255 cut-off, early stop at
    transmittance 1e-4, near/far culling, eps2d low-pass, antialiased option, SH 0-3). CPU only;
    renders in the scene's dtype; gradients flow to ``cam_from_world``, the Gaussian parameters
    and ``background``. See :class:`CompiledRendererConfig` for the options.
    """

    supported_devices = ("cpu",)  # numba CPU kernels (lsgsfw.devices refuses pipeline.device=cuda with it)
    renders_pixel_subsets = True  # the tiles without a wanted pixel take no Gaussian (render(..., pixels=))

    def __init__(self, cfg: Any = None) -> None:
        self.cfg = to_schema(CompiledRendererConfig, cfg)
        if not 0 < self.cfg.tile_size <= TILE_MAX or self.cfg.num_threads < 0:
            raise ValueError(
                f"CompiledRendererConfig: tile_size must be in 1..{TILE_MAX} and num_threads >= 0 (0 = torch's), "
                f"got {self.cfg}"
            )
        if self.cfg.near <= 0 or self.cfg.far <= self.cfg.near:
            raise ValueError(f"CompiledRendererConfig: need 0 < near < far, got near={self.cfg.near} far={self.cfg.far}")

    def view(self, camera: Camera) -> View:
        cfg = self.cfg
        # plain floats and ints: numba compiles the kernels once per argument type
        return View(float(camera.fx), float(camera.fy), float(camera.cx), float(camera.cy), int(camera.width),
                    int(camera.height), float(cfg.near), float(cfg.far), float(cfg.eps2d), bool(cfg.antialiased),
                    int(cfg.tile_size))

    def set_threads(self) -> None:
        """Kernel threads: the configured number, else torch's, at most what numba started with."""
        wanted = self.cfg.num_threads or torch.get_num_threads()
        numba.set_num_threads(max(1, min(wanted, numba.config.NUMBA_NUM_THREADS)))

    def render(
        self,
        scene: GaussianScene,
        camera: Camera,
        cam_from_world: torch.Tensor,
        background: torch.Tensor | None = None,
        *,
        pixels: torch.Tensor | None = None,
    ) -> RenderOutput:
        if scene.device.type != "cpu":
            raise ValueError(f"renderer=compiled runs on the CPU only, got a scene on {scene.device} (use renderer=torch)")
        if scene.dtype not in (torch.float32, torch.float64):
            raise ValueError(f"renderer=compiled renders float32 or float64 maps, got {scene.dtype}")
        if self.cfg.sh_degree >= 0:
            scene = scene.with_sh_degree(self.cfg.sh_degree)
        self.set_threads()
        batch_shape, poses, background = batched_render_inputs(cam_from_world, background, scene.dtype, scene.device)
        view = self.view(camera)
        needed = None if pixels is None else needed_tiles(pixels, poses.shape[0], view)
        rgb, depth, alpha, num_visible = RenderGaussians.apply(
            scene.means, scene.quats, scene.scales, scene.opacities, scene.sh.contiguous(), poses, background, view,
            scene.dtype, needed,
        )
        H, W = camera.height, camera.width
        return RenderOutput(
            rgb=rgb.reshape(*batch_shape, H, W, 3),
            depth=depth.reshape(*batch_shape, H, W),
            alpha=alpha.reshape(*batch_shape, H, W),
            num_visible=int(num_visible),
        )


def needed_tiles(pixels: torch.Tensor, num_poses: int, view: View) -> np.ndarray:
    """``[B tiles]`` uint8: 1 for each tile of each image with a wanted pixel; ``pixels`` ``[H, W]`` (every
    pose) or ``[B, H, W]`` bool. ValueError naming the shape when it fits neither."""
    height, width, size = view.height, view.width, view.tile_size
    if pixels.shape[-2:] != (height, width) or pixels.dim() not in (2, 3) or (pixels.dim() == 3 and pixels.shape[0] != num_poses):
        raise ValueError(f"render(pixels=): need [{height}, {width}] or [{num_poses}, {height}, {width}], got {tuple(pixels.shape)}")
    tiles_x, tiles_y = view.tiles
    wanted = pixels.detach().to("cpu", torch.bool).reshape(-1, height, width)
    padded = torch.zeros(wanted.shape[0], tiles_y * size, tiles_x * size, dtype=torch.bool)
    padded[:, :height, :width] = wanted
    per_tile = padded.reshape(-1, tiles_y, size, tiles_x, size).any(4).any(2).reshape(-1, tiles_y * tiles_x)
    return per_tile.expand(num_poses, -1).to(torch.uint8).contiguous().reshape(-1).numpy()
