"""Built-in plugin renderer_torch: the ``torch`` renderer (tile-based 3DGS rasterizer in PyTorch)."""

from __future__ import annotations

from lsgsfw.plugin import hookimpl

from .config import TorchRendererConfig

__all__ = ["TorchRenderer", "TorchRendererConfig", "lsgsfw_register"]


@hookimpl
def lsgsfw_register(registry):
    def factory(cfg):
        from .renderer import TorchRenderer

        return TorchRenderer(cfg)

    registry.add("renderer", "torch", factory, TorchRendererConfig)


def __getattr__(name: str):
    if name == "TorchRenderer":  # lazy, so that listing plugins does not import the rasterizer
        from .renderer import TorchRenderer

        return TorchRenderer
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
