"""Built-in plugin search_photometric: the Phase-2 camera-centre search (`searcher=photometric`)."""

from lsgsfw.plugin import hookimpl

from .config import PhotometricSearchConfig


@hookimpl
def lsgsfw_register(registry):
    def factory(cfg):
        from .searcher import PhotometricSearcher

        return PhotometricSearcher(cfg)

    registry.add("searcher", "photometric", factory, PhotometricSearchConfig)
