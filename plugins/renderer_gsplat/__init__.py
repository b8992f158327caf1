"""Built-in plugin renderer_gsplat: the ``gsplat`` renderer (gsplat's CUDA rasterizer, optional extra ``[gsplat]``).

Without CUDA it runs through gsplat's pure-PyTorch reference functions: a slow path for checks.
"""

from __future__ import annotations

from lsgsfw.plugin import hookimpl

from .config import GsplatRendererConfig

__all__ = ["GsplatRenderer", "GsplatRendererConfig", "lsgsfw_register"]


@hookimpl
def lsgsfw_register(registry):
    def factory(cfg):
        from .renderer import GsplatRenderer

        return GsplatRenderer(cfg)

    registry.add("renderer", "gsplat", factory, GsplatRendererConfig)


def __getattr__(name: str):
    if name == "GsplatRenderer":  # lazy: listing plugins must not import torch's rasterizer or gsplat
        from .renderer import GsplatRenderer

        return GsplatRenderer
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
