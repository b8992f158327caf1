"""Built-in plugin refine_laplacian: Phase-3 photometric refinement with the Laplacian mask (`refiner=laplacian`).

The masks are options of the nested config group ``refiner/mask`` (see ``masks/``).
"""

from lsgsfw.plugin import hookimpl

from .config import LaplacianRefinerConfig


@hookimpl
def lsgsfw_register(registry):
    from .masks import MASKS

    def factory(cfg):
        from .refiner import LaplacianRefiner

        return LaplacianRefiner(cfg)

    registry.add("refiner", "laplacian", factory, LaplacianRefinerConfig)
    MASKS.store(registry, "refiner/mask")
