"""Built-in plugin search_photometric: Phase-2 camera-centre searches along the anchor ray.

``searcher=photometric`` is the paper's (render every candidate, L1, gradient-weighted choice);
``searcher=authors_reprojection`` the released code's (point-cloud reprojection, MSE, window vote).
"""

from lsgsfw.plugin import hookimpl

from .config import AuthorsReprojectionSearchConfig, PhotometricSearchConfig


@hookimpl
def lsgsfw_register(registry):
    def photometric(cfg):
        from .searcher import PhotometricSearcher

        return PhotometricSearcher(cfg)

    def authors_reprojection(cfg):
        from .searcher import AuthorsReprojectionSearcher

        return AuthorsReprojectionSearcher(cfg)

    registry.add("searcher", "photometric", photometric, PhotometricSearchConfig)
    registry.add("searcher", "authors_reprojection", authors_reprojection, AuthorsReprojectionSearchConfig)
