"""Built-in plugin renderer_compiled: the ``compiled`` renderer (tile-based 3DGS rasterizer in numba)."""

from __future__ import annotations

from lsgsfw.plugin import hookimpl

from .config import CompiledRendererConfig

__all__ = ["CompiledRenderer", "CompiledRendererConfig", "lsgsfw_register"]


@hookimpl
def lsgsfw_register(registry):
    def factory(cfg):
        from .renderer import CompiledRenderer

        return CompiledRenderer(cfg)

    registry.add("renderer", "compiled", factory, CompiledRendererConfig)


def __getattr__(name: str):
    if name == "CompiledRenderer":  # lazy: listing plugins must not import numba or compile kernels
        from .renderer import CompiledRenderer

        return CompiledRenderer
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
