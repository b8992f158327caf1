"""Built-in plugin retrieval_anyloc: AnyLoc VLAD retrieval (Phase 1), DenseVLAD or DINOv2 features.

Registers the retriever ``anyloc`` (schema :class:`AnyLocRetrieverConfig`); its backbones are the
options of the nested config group ``retriever/backbone`` (``dense_sift``, ``dinov2``).
"""

from lsgsfw.plugin import hookimpl

from .config import AnyLocRetrieverConfig


@hookimpl
def lsgsfw_register(registry):
    from .backbone import BACKBONES

    def factory(cfg):
        from .retriever import AnyLocRetriever  # heavy imports only when the retriever is built

        return AnyLocRetriever(cfg)

    registry.add("retriever", "anyloc", factory, AnyLocRetrieverConfig)
    BACKBONES.store(registry, "retriever/backbone")
