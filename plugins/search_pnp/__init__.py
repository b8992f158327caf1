"""Built-in plugin search_pnp: structure-based Phase 2 (`searcher=pnp`), the weight-free HLoc analogue."""

from lsgsfw.plugin import hookimpl

from .config import PnPSearchConfig


@hookimpl
def lsgsfw_register(registry):
    def factory(cfg):
        from .searcher import PnPSearcher

        return PnPSearcher(cfg)

    registry.add("searcher", "pnp", factory, PnPSearchConfig)
