"""Built-in plugin refine_laplacian: Phase-3 photometric refinement with the Laplacian mask (`refiner=laplacian`)."""

from lsgsfw.plugin import hookimpl

from .config import LaplacianRefinerConfig


@hookimpl
def lsgsfw_register(registry):
    def factory(cfg):
        from .refiner import LaplacianRefiner

        return LaplacianRefiner(cfg)

    registry.add("refiner", "laplacian", factory, LaplacianRefinerConfig)
