"""GsplatRenderer: the Renderer interface on gsplat's ``rasterization`` (CUDA), with a slow CPU check path."""

from __future__ import annotations

import logging
from typing import Any, Callable

import torch

from lsgsfw.errors import MissingExtraError
from lsgsfw.interfaces import Renderer
from lsgsfw.interfaces.renderer import batched_render_inputs
from lsgsfw.plugin.schema import to_schema
from lsgsfw.types import Camera, GaussianScene, RenderOutput

from .config import BACKENDS, GsplatRendererConfig
from .conventions import rasterization_arguments, render_output, visible_count

log = logging.getLogger("lsgsfw")

INSTALL_HINT = "pip install -e '.[gsplat]' (or pip install 'gsplat>=1.4')"


def import_gsplat():
    """The gsplat module, or a one-line MissingExtraError (an ImportError) that says how to install it."""
    try:
        import gsplat
    except ImportError as error:
        raise MissingExtraError(f"renderer=gsplat needs the gsplat package, which is not installed: {INSTALL_HINT}") from error
    return gsplat


class GsplatRenderer(Renderer):
    """gsplat's differentiable 3DGS rasterizer behind lsgsfw's Renderer interface.

    A scene on a CUDA device renders through gsplat's CUDA kernels (float32, as they require; the
    outputs are float32); a scene on the CPU through :mod:`.torch_reference` (in the scene's dtype,
    slow: for checks). ``backend`` (:data:`config.BACKENDS`) can force one of them. Gradients flow
    to ``cam_from_world``, the Gaussian parameters and ``background``.
    """

    supported_devices = ("cpu", "cuda")

    def __init__(self, cfg: Any = None) -> None:
        self.cfg = to_schema(GsplatRendererConfig, cfg)
        if self.cfg.backend not in BACKENDS:
            raise ValueError(f"renderer=gsplat: backend={self.cfg.backend} is not one of {', '.join(BACKENDS)}")
        if self.cfg.near <= 0 or self.cfg.far <= self.cfg.near:
            raise ValueError(f"renderer=gsplat: need 0 < near < far, got near={self.cfg.near} far={self.cfg.far}")
        if self.cfg.tile_size <= 0 or self.cfg.eps2d < 0:
            raise ValueError(f"renderer=gsplat: tile_size must be positive and eps2d >= 0, got {self.cfg.tile_size}, {self.cfg.eps2d}")
        if self.cfg.backend == "cuda" and not torch.cuda.is_available():
            raise ValueError("renderer=gsplat backend=cuda: CUDA is not available on this machine (backend=auto uses the CPU check path)")
        self._gsplat = import_gsplat()
        self._warned_cpu = False

    def backend_for(self, device: torch.device) -> str:
        """``cuda`` or ``torch_reference``: the path a scene on ``device`` renders through."""
        on_cuda = device.type == "cuda"
        if self.cfg.backend == "cuda" and not on_cuda:
            raise ValueError(f"renderer=gsplat backend=cuda: the scene is on {device}; run with pipeline.device=cuda or backend=auto")
        if self.cfg.backend == "torch_reference" or not on_cuda:
            return "torch_reference"
        return "cuda"

    def _rasterize_fn(self, backend: str) -> Callable[..., tuple[torch.Tensor, torch.Tensor, dict]]:
        if backend == "cuda":
            return self._gsplat.rasterization
        if not self._warned_cpu and torch.cuda.is_available():
            log.warning("renderer=gsplat: the scene is on the CPU, so gsplat's slow PyTorch reference path renders it "
                        "(for checks); pipeline.device=cuda renders with gsplat's CUDA kernels")
            self._warned_cpu = True
        from .torch_reference import rasterization

        return rasterization

    def render(
        self,
        scene: GaussianScene,
        camera: Camera,
        cam_from_world: torch.Tensor,
        background: torch.Tensor | None = None,
    ) -> RenderOutput:
        backend = self.backend_for(scene.device)
        dtype = torch.float32 if backend == "cuda" else scene.dtype  # gsplat's kernels are float32 only
        batch_shape, poses, background = batched_render_inputs(cam_from_world, background, dtype, scene.device)
        if scene.dtype != dtype:
            scene = scene.to(dtype=dtype)
        arguments = rasterization_arguments(scene, camera, poses, background, self.cfg)
        render_colors, render_alphas, meta = self._rasterize_fn(backend)(**arguments)
        return render_output(render_colors, render_alphas, tuple(batch_shape), visible_count(meta))
