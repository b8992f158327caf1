"""Built-in plugin retrieval_anyloc: AnyLoc VLAD retrieval (Phase 1), DenseVLAD or DINOv2 features.

Registers the retriever ``anyloc`` (schema :class:`AnyLocRetrieverConfig`).
"""

from lsgsfw.plugin import hookimpl

from .config import AnyLocRetrieverConfig


@hookimpl
def lsgsfw_register(registry):
    def factory(cfg):
        from .retriever import AnyLocRetriever  # heavy imports only when the retriever is built

        return AnyLocRetriever(cfg)

    registry.add("retriever", "anyloc", factory, AnyLocRetrieverConfig)
